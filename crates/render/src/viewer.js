// choreo's dance viewer: plays the dancers of the `dance` JSON in sync with the page's audio
// element (the audio clock drives the animation, so pausing, scrubbing and speed changes keep
// them together). Test hooks are on `window.choreo`.
(() => {
  'use strict';
  const errors = window.choreoErrors();

  const data = JSON.parse(document.getElementById('dance').textContent);
  const fps = data.fps;
  const frames = data.frames;
  const joints = data.joints;
  const duration = frames / fps;
  const audio = document.getElementById('song');

  const canvas = document.getElementById('view');
  const stage = window.choreoStage(canvas, { ...data, dancers: data.dancers.length });
  const joint = (d, f, j) => {
    const o = (f * joints + j) * 3;
    const x = data.dancers[d];
    return new THREE.Vector3(x[o], x[o + 1], x[o + 2]);
  };
  let shown = -1;
  const pose = (f) => {
    stage.pose((d, j) => joint(d, f, j));
    shown = f;
  };

  // Frame every dancer in every frame.
  const box = new THREE.Box3();
  for (let d = 0; d < data.dancers.length; d++) {
    for (let f = 0; f < frames; f += 6) {
      for (let j = 0; j < joints; j++) box.expandByPoint(joint(d, f, j));
    }
  }
  stage.frame(box);

  // The clock: the audio element's when there is a song, else the page's own.
  let playing = false;
  let base = 0;
  let started = 0;
  let speed = 1;
  const now = () => {
    if (audio) return audio.currentTime;
    return playing ? Math.min(duration, base + ((performance.now() - started) / 1000) * speed) : base;
  };
  const frameAt = (t) => Math.max(0, Math.min(frames - 1, Math.floor(t * fps + 1e-6)));

  const playButton = document.getElementById('play');
  const scrub = document.getElementById('scrub');
  const clock = document.getElementById('clock');
  const speedSelect = document.getElementById('speed');
  scrub.max = String(duration);
  scrub.step = String(1 / fps);

  const resize = () => stage.resize(document.getElementById('bar'));
  window.addEventListener('resize', resize);
  resize();

  const draw = () => {
    const t = now();
    const f = frameAt(t);
    if (f !== shown) pose(f);
    stage.render();
    scrub.value = String(t);
    clock.textContent = t.toFixed(2) + ' / ' + duration.toFixed(2) + ' s';
  };
  const loop = () => {
    draw();
    if (!audio && playing && now() >= duration) setPlaying(false);
    requestAnimationFrame(loop);
  };

  const setPlaying = (on) => {
    if (audio) {
      if (on) {
        audio.play().catch((e) => errors.push('audio: ' + e));
      } else {
        audio.pause();
      }
    } else {
      base = now();
      started = performance.now();
    }
    playing = on;
    playButton.textContent = on ? 'Pause' : 'Play';
  };
  if (audio) {
    audio.addEventListener('pause', () => { playing = false; playButton.textContent = 'Play'; });
    audio.addEventListener('play', () => { playing = true; playButton.textContent = 'Pause'; });
  }
  playButton.addEventListener('click', () => setPlaying(!playing));
  window.addEventListener('keydown', (e) => {
    if (e.code === 'Space') {
      e.preventDefault();
      setPlaying(!playing);
    }
  });
  const seek = (t) => new Promise((resolve) => {
    const t2 = Math.max(0, Math.min(duration, t));
    const done = () => {
      draw();
      resolve(state());
    };
    if (audio && Math.abs(audio.currentTime - t2) > 1e-6) {
      audio.addEventListener('seeked', done, { once: true });
      audio.currentTime = t2;
    } else {
      if (!audio) {
        base = t2;
        started = performance.now();
      }
      done();
    }
  });
  scrub.addEventListener('input', () => seek(Number(scrub.value)));
  speedSelect.addEventListener('change', () => {
    const s = Number(speedSelect.value);
    if (audio) {
      audio.playbackRate = s;
    } else {
      base = now();
      started = performance.now();
    }
    speed = s;
  });

  const state = () => ({ time: now(), frame: shown, fps, frames });
  const project = (d, j) => stage.project(joint(d, shown, j));
  const pixel = stage.pixel;
  const colour = stage.colour;
  window.choreo = { errors, seek, state, project, pixel, data, colour };

  requestAnimationFrame(loop);
  // `#t=SECONDS` opens the page paused at that time.
  const m = /t=([0-9.]+)/.exec(location.hash);
  if (m) seek(Number(m[1]));
})();
