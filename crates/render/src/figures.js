// choreo's stage and dancer figures in three.js, shared by the dance viewer and the live page:
// `choreoStage(canvas, spec)` builds the floor, one figure per dancer (a cylinder per bone, a
// ball per joint as thick as its bones, a head ball, a shadow disc) and an orbiting camera.
// `spec` holds `joints`, `bones` ([parent, child, side, radius]), `head`, `head_radius`,
// `floor`, `centre` ([x, z]) and `dancers` (how many). `choreoErrors()` collects the page's
// errors and console errors, for the tests.
window.choreoErrors = () => {
  const errors = [];
  window.addEventListener('error', (e) => errors.push(String(e.message || e)));
  const consoleError = console.error.bind(console);
  console.error = (...args) => {
    errors.push(args.map(String).join(' '));
    consoleError(...args);
  };
  return errors;
};

window.choreoStage = (canvas, spec) => {
  'use strict';
  const joints = spec.joints;
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x1c2030);
  scene.add(new THREE.HemisphereLight(0xe4e8ff, 0x383c48, 1.4));
  const sun = new THREE.DirectionalLight(0xffffff, 1.8);
  sun.position.set(3, 6, 5);
  scene.add(sun);

  // The floor and a grid around the whole dance.
  const [cx, cz] = spec.centre;
  const floor = new THREE.Mesh(
    new THREE.CircleGeometry(16, 64),
    new THREE.MeshLambertMaterial({ color: 0x464a56 })
  );
  floor.rotation.x = -Math.PI / 2;
  floor.position.set(cx, spec.floor, cz);
  scene.add(floor);
  const grid = new THREE.GridHelper(24, 48, 0x8a8fa0, 0x5c6170);
  grid.position.set(cx, spec.floor + 0.01, cz);
  scene.add(grid);

  const colour = { left: 0x3a86e6, right: 0xec8034, centre: 0xd6d8de, head: 0xecc4a0 };
  const material = {};
  for (const k of Object.keys(colour)) {
    material[k] = new THREE.MeshLambertMaterial({ color: colour[k] });
  }
  const shadowMaterial = new THREE.MeshBasicMaterial({
    color: 0x000000, transparent: true, opacity: 0.35, depthWrite: false,
  });
  const cylinder = new THREE.CylinderGeometry(1, 1, 1, 18);
  const ball = new THREE.SphereGeometry(1, 24, 16);
  const disc = new THREE.CircleGeometry(1, 32);

  // A joint's ball takes the colour of the bone that ends at it.
  const ballSide = new Array(joints).fill('centre');
  for (const [, c, side] of spec.bones) ballSide[c] = side;
  const figure = () => {
    const radius = new Array(joints).fill(0);
    const bones = spec.bones.map(([p, c, side, r]) => {
      radius[p] = Math.max(radius[p], r);
      if (c !== spec.head) radius[c] = Math.max(radius[c], r);
      const mesh = new THREE.Mesh(cylinder, material[side]);
      scene.add(mesh);
      return { p, c, r, mesh };
    });
    const balls = [];
    radius.forEach((r, j) => {
      if (r > 0) {
        const mesh = new THREE.Mesh(ball, material[ballSide[j]]);
        mesh.scale.setScalar(r);
        scene.add(mesh);
        balls.push({ j, mesh });
      }
    });
    let head = null;
    if (spec.head !== null) {
      head = new THREE.Mesh(ball, material.head);
      head.scale.setScalar(spec.head_radius);
      scene.add(head);
    }
    const shadow = new THREE.Mesh(disc, shadowMaterial);
    shadow.rotation.x = -Math.PI / 2;
    shadow.scale.setScalar(0.4);
    scene.add(shadow);
    return { bones, balls, head, shadow };
  };
  const figures = [];
  for (let d = 0; d < spec.dancers; d++) figures.push(figure());

  // Sets every figure from `joint(d, j)`, the position of joint j of dancer d.
  const up = new THREE.Vector3(0, 1, 0);
  const pose = (joint) => {
    figures.forEach((fig, d) => {
      for (const b of fig.bones) {
        const a = joint(d, b.p);
        const c = joint(d, b.c);
        const dir = c.clone().sub(a);
        const len = dir.length();
        b.mesh.visible = len > 1e-3 && b.c !== spec.head;
        if (!b.mesh.visible) continue;
        b.mesh.position.copy(a).add(c).multiplyScalar(0.5);
        b.mesh.scale.set(b.r, len, b.r);
        b.mesh.quaternion.setFromUnitVectors(up, dir.divideScalar(len));
      }
      for (const b of fig.balls) b.mesh.position.copy(joint(d, b.j));
      if (fig.head) fig.head.position.copy(joint(d, spec.head));
      let sx = 0;
      let sz = 0;
      for (let j = 0; j < joints; j++) {
        const p = joint(d, j);
        sx += p.x;
        sz += p.z;
      }
      fig.shadow.position.set(sx / joints, spec.floor + 0.004, sz / joints);
    });
  };

  // A camera in front of the dancers, a little to their left and above, far enough to see
  // everything in `box` (a THREE.Box3); the user orbits it.
  const camera = new THREE.PerspectiveCamera(32, 16 / 9, 0.1, 100);
  const controls = new THREE.OrbitControls(camera, canvas);
  controls.enableDamping = false;
  const frame = (box) => {
    const target = box.getCenter(new THREE.Vector3());
    const size = box.getSize(new THREE.Vector3());
    const reach = 0.5 * Math.max(size.y, size.x / 1.6, 1.8) / Math.tan((camera.fov / 2) * Math.PI / 180);
    const distance = 1.5 * reach + 0.5 * size.z;
    camera.position.set(
      target.x + distance * Math.sin(0.4) * Math.cos(0.22),
      target.y + distance * Math.sin(0.22),
      target.z + distance * Math.cos(0.4) * Math.cos(0.22)
    );
    controls.target.copy(target);
    controls.update();
  };

  // Fits the canvas to the window above `bar`.
  const resize = (bar) => {
    const w = window.innerWidth;
    const h = Math.max(1, window.innerHeight - bar.offsetHeight);
    renderer.setSize(w, h, false);
    canvas.style.width = w + 'px';
    canvas.style.height = h + 'px';
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  };
  const render = () => {
    controls.update();
    renderer.render(scene, camera);
  };
  // The canvas pixel (x, y from the top left) where `v` projects, and a pixel's colour.
  const project = (v) => {
    const p = v.clone().project(camera);
    return [((p.x + 1) / 2) * canvas.width, ((1 - p.y) / 2) * canvas.height];
  };
  const pixel = (x, y) => {
    const gl = renderer.getContext();
    const px = new Uint8Array(4);
    gl.readPixels(Math.round(x), canvas.height - 1 - Math.round(y), 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    return Array.from(px.slice(0, 3));
  };
  return { pose, frame, resize, render, project, pixel, colour, camera };
};
