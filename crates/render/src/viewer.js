// choreo's dance viewer: plays the dancers of the `dance` JSON in sync with the page's audio
// element (the audio clock drives the animation, so pausing, scrubbing and speed changes keep
// them together). Test hooks are on `window.choreo`.
(() => {
  'use strict';
  const errors = [];
  window.addEventListener('error', (e) => errors.push(String(e.message || e)));
  const consoleError = console.error.bind(console);
  console.error = (...args) => {
    errors.push(args.map(String).join(' '));
    consoleError(...args);
  };

  const data = JSON.parse(document.getElementById('dance').textContent);
  const fps = data.fps;
  const frames = data.frames;
  const joints = data.joints;
  const duration = frames / fps;
  const audio = document.getElementById('song');

  const canvas = document.getElementById('view');
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(1);
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x1c2030);
  scene.add(new THREE.HemisphereLight(0xe4e8ff, 0x383c48, 1.4));
  const sun = new THREE.DirectionalLight(0xffffff, 1.8);
  sun.position.set(3, 6, 5);
  scene.add(sun);

  // The floor and a grid around the whole dance.
  const [cx, cz] = data.centre;
  const floor = new THREE.Mesh(
    new THREE.CircleGeometry(16, 64),
    new THREE.MeshLambertMaterial({ color: 0x464a56 })
  );
  floor.rotation.x = -Math.PI / 2;
  floor.position.set(cx, data.floor, cz);
  scene.add(floor);
  const grid = new THREE.GridHelper(24, 48, 0x8a8fa0, 0x5c6170);
  grid.position.set(cx, data.floor + 0.01, cz);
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

  // One figure per dancer: a cylinder per bone, a ball per joint (as thick as its bones), a
  // head ball and a shadow disc.
  // A joint's ball takes the colour of the bone that ends at it.
  const ballSide = new Array(joints).fill('centre');
  for (const [, c, side] of data.bones) ballSide[c] = side;
  const figures = data.dancers.map(() => {
    const radius = new Array(joints).fill(0);
    const bones = data.bones.map(([p, c, side, r]) => {
      radius[p] = Math.max(radius[p], r);
      if (c !== data.head) radius[c] = Math.max(radius[c], r);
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
    if (data.head !== null) {
      head = new THREE.Mesh(ball, material.head);
      head.scale.setScalar(data.head_radius);
      scene.add(head);
    }
    const shadow = new THREE.Mesh(disc, shadowMaterial);
    shadow.rotation.x = -Math.PI / 2;
    shadow.scale.setScalar(0.4);
    scene.add(shadow);
    return { bones, balls, head, shadow };
  });

  const joint = (d, f, j) => {
    const o = (f * joints + j) * 3;
    const x = data.dancers[d];
    return new THREE.Vector3(x[o], x[o + 1], x[o + 2]);
  };
  const up = new THREE.Vector3(0, 1, 0);
  let shown = -1;
  const pose = (f) => {
    figures.forEach((fig, d) => {
      for (const b of fig.bones) {
        const a = joint(d, f, b.p);
        const c = joint(d, f, b.c);
        const dir = c.clone().sub(a);
        const len = dir.length();
        b.mesh.visible = len > 1e-3 && b.c !== data.head;
        if (!b.mesh.visible) continue;
        b.mesh.position.copy(a).add(c).multiplyScalar(0.5);
        b.mesh.scale.set(b.r, len, b.r);
        b.mesh.quaternion.setFromUnitVectors(up, dir.divideScalar(len));
      }
      for (const b of fig.balls) b.mesh.position.copy(joint(d, f, b.j));
      if (fig.head) fig.head.position.copy(joint(d, f, data.head));
      let sx = 0;
      let sz = 0;
      for (let j = 0; j < joints; j++) {
        const p = joint(d, f, j);
        sx += p.x;
        sz += p.z;
      }
      fig.shadow.position.set(sx / joints, data.floor + 0.004, sz / joints);
    });
    shown = f;
  };

  // A camera in front of the dancers, a little to their left and above, far enough to see
  // all of them in every frame; the user orbits it.
  const camera = new THREE.PerspectiveCamera(32, 16 / 9, 0.1, 100);
  const box = new THREE.Box3();
  for (let d = 0; d < data.dancers.length; d++) {
    for (let f = 0; f < frames; f += 6) {
      for (let j = 0; j < joints; j++) box.expandByPoint(joint(d, f, j));
    }
  }
  const target = box.getCenter(new THREE.Vector3());
  const size = box.getSize(new THREE.Vector3());
  const reach = 0.5 * Math.max(size.y, size.x / 1.6, 1.8) / Math.tan((camera.fov / 2) * Math.PI / 180);
  const distance = 1.5 * reach + 0.5 * size.z;
  camera.position.set(
    target.x + distance * Math.sin(0.4) * Math.cos(0.22),
    target.y + distance * Math.sin(0.22),
    target.z + distance * Math.cos(0.4) * Math.cos(0.22)
  );
  const controls = new THREE.OrbitControls(camera, canvas);
  controls.target.copy(target);
  controls.enableDamping = false;
  controls.update();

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

  const resize = () => {
    const w = window.innerWidth;
    const h = Math.max(1, window.innerHeight - document.getElementById('bar').offsetHeight);
    renderer.setSize(w, h, false);
    canvas.style.width = w + 'px';
    canvas.style.height = h + 'px';
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
  };
  window.addEventListener('resize', resize);
  resize();

  const draw = () => {
    const t = now();
    const f = frameAt(t);
    if (f !== shown) pose(f);
    controls.update();
    renderer.render(scene, camera);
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
  const project = (d, j) => {
    const v = joint(d, shown, j).project(camera);
    return [((v.x + 1) / 2) * canvas.width, ((1 - v.y) / 2) * canvas.height];
  };
  const pixel = (x, y) => {
    const gl = renderer.getContext();
    const px = new Uint8Array(4);
    gl.readPixels(Math.round(x), canvas.height - 1 - Math.round(y), 1, 1, gl.RGBA, gl.UNSIGNED_BYTE, px);
    return Array.from(px.slice(0, 3));
  };
  window.choreo = { errors, seek, state, project, pixel, data, colour };

  requestAnimationFrame(loop);
  // `#t=SECONDS` opens the page paused at that time.
  const m = /t=([0-9.]+)/.exec(location.hash);
  if (m) seek(Number(m[1]));
})();
