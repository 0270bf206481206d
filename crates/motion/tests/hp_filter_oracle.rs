//! HP filter versus statsmodels on fixtures made by `tools/oracles/hp_filter_fixtures.py`.

use choreo_motion::filter::hp_filter;

#[derive(serde::Deserialize)]
struct Case {
    name: String,
    lambda: f64,
    series: Vec<f64>,
    trend: Vec<f64>,
}

#[derive(serde::Deserialize)]
struct Fixture {
    cases: Vec<Case>,
}

#[test]
fn matches_statsmodels_hpfilter_to_1e_6() {
    let text = include_str!("fixtures/hp_filter.json");
    let fixture: Fixture = serde_json::from_str(text).expect("fixture parses");
    assert!(fixture.cases.len() >= 18);
    let mut worst = 0.0f64;
    for c in &fixture.cases {
        let ours = hp_filter(&c.series, c.lambda);
        assert_eq!(ours.len(), c.trend.len());
        let diff = ours
            .iter()
            .zip(&c.trend)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max);
        assert!(
            diff < 1e-6,
            "{} λ={}: max |diff| {diff:e}",
            c.name,
            c.lambda
        );
        worst = worst.max(diff);
    }
    eprintln!(
        "HP filter vs statsmodels: max abs diff {worst:e} over {} cases",
        fixture.cases.len()
    );
}
