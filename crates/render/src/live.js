// choreo's live page: sends a song to the server's `/v1/live` WebSocket and shows the dancers
// it streams back, frame by frame, while the song plays here from the same file. The frame
// format is the server's: a text `start` message, then per frame the index (u32 LE) and every
// dancer's joints as f32 LE x y z. `?song=sample&dancers=N&seconds=S&from=F` starts at once
// with the server's sample song. Test hooks are on `window.choreo`.
(() => {
  'use strict';
  const errors = window.choreoErrors();

  const figure = JSON.parse(document.getElementById('figure').textContent);
  const joints = figure.joints;
  const canvas = document.getElementById('view');
  const audio = document.getElementById('song');
  const status = document.getElementById('status');
  const hint = document.getElementById('hint');
  const go = document.getElementById('go');
  const fileInput = document.getElementById('file');
  const dancersInput = document.getElementById('dancers');
  const secondsInput = document.getElementById('seconds');
  const fromInput = document.getElementById('from');
  const bar = document.getElementById('bar');

  let song = null;
  let stage = null;
  let socket = null;
  // What the stream did: for the status line and the test hooks.
  const seen = { connected: false, started: false, ended: false, error: null,
    frames: 0, expected: 0, dancers: 0, first: null, last: null, gaps: 0 };

  const setSong = (blob, name) => {
    song = blob;
    audio.src = URL.createObjectURL(blob);
    go.disabled = false;
    status.textContent = name + ': press Dance';
  };
  fileInput.addEventListener('change', () => {
    const f = fileInput.files[0];
    if (f) setSong(f, f.name);
  });
  const sampleSong = () => fetch('/v1/sample-song')
    .then((r) => {
      if (!r.ok) throw new Error('the sample song: HTTP ' + r.status);
      return r.blob();
    })
    .then((b) => setSong(b, 'sample song'));
  document.getElementById('sample').addEventListener('click', () => {
    sampleSong().catch((e) => errors.push(String(e)));
  });

  const stop = () => {
    if (socket) socket.close();
    socket = null;
    audio.pause();
    go.textContent = 'Dance';
  };

  const start = () => {
    stop();
    const params = new URLSearchParams({ dancers: dancersInput.value || '1' });
    if (secondsInput.value) params.set('seconds', secondsInput.value);
    const from = Number(fromInput.value) || 0;
    if (from > 0) params.set('from', String(from));
    const url = (location.protocol === 'https:' ? 'wss://' : 'ws://') + location.host + '/v1/live?' + params;
    Object.assign(seen, { connected: false, started: false, ended: false, error: null,
      frames: 0, expected: 0, first: null, last: null, gaps: 0 });
    let lastIndex = -1;
    const ws = new WebSocket(url);
    socket = ws;
    ws.binaryType = 'arraybuffer';
    go.textContent = 'Stop';
    status.textContent = 'sending the song';
    ws.onopen = () => {
      seen.connected = true;
      song.arrayBuffer().then((bytes) => ws.send(bytes));
    };
    ws.onmessage = (m) => {
      if (typeof m.data === 'string') {
        const msg = JSON.parse(m.data);
        if (msg.type === 'start') {
          seen.started = true;
          seen.expected = msg.frames;
          seen.dancers = msg.dancers;
          stage = window.choreoStage(canvas, { ...figure, dancers: msg.dancers, floor: 0, centre: [0, 0] });
          stage.resize(bar);
          hint.style.display = 'none';
          status.textContent = 'sampling';
        } else if (msg.type === 'end') {
          seen.ended = true;
          status.textContent = seen.frames + ' frames, the dance is over';
        } else if (msg.type === 'error') {
          seen.error = msg.error;
          status.textContent = msg.error.code + ': ' + msg.error.message;
        }
        return;
      }
      const view = new DataView(m.data);
      const index = view.getUint32(0, true);
      const pos = new Float32Array(m.data, 4);
      if (index !== lastIndex + 1) seen.gaps += 1;
      lastIndex = index;
      if (seen.frames === 0) {
        // The song starts with the first frame (where the dance joins it), and the camera
        // frames it.
        audio.currentTime = from;
        audio.play().catch((e) => errors.push('audio: ' + e));
        const box = new THREE.Box3();
        for (let k = 0; k + 2 < pos.length; k += 3) box.expandByPoint(new THREE.Vector3(pos[k], pos[k + 1], pos[k + 2]));
        box.expandByScalar(0.5);
        stage.frame(box);
        seen.first = Array.from(pos);
      }
      seen.frames += 1;
      seen.last = pos;
      status.textContent = 'frame ' + index + ' of ' + seen.expected + (seen.gaps ? ', ' + seen.gaps + ' gaps' : '');
    };
    ws.onclose = () => {
      if (socket === ws) {
        socket = null;
        go.textContent = 'Dance';
      }
    };
    ws.onerror = () => errors.push('the WebSocket to ' + url + ' failed');
  };
  go.addEventListener('click', () => (socket ? stop() : start()));

  const joint = (d, j) => {
    const o = (d * joints + j) * 3;
    const p = seen.last;
    return new THREE.Vector3(p[o], p[o + 1], p[o + 2]);
  };
  let shown = null;
  const loop = () => {
    if (stage) {
      if (seen.last && seen.last !== shown) {
        stage.pose(joint);
        shown = seen.last;
      }
      stage.render();
    }
    requestAnimationFrame(loop);
  };
  window.addEventListener('resize', () => stage && stage.resize(bar));
  requestAnimationFrame(loop);

  // What the test reads: the stream's counts, how far the joints moved from the first frame
  // (m, the largest), the share of joints of the newest frame drawn inside the canvas, and
  // the colour drawn where each dancer's head projects.
  const state = () => {
    let moved = 0;
    let inside = 0;
    const heads = [];
    if (seen.first && seen.last) {
      stage.pose(joint);
      shown = seen.last;
      stage.render();
      for (let d = 0; d < seen.dancers; d++) {
        const [x, y] = stage.project(joint(d, figure.head));
        heads.push(stage.pixel(x, y));
      }
      for (let k = 0; k < seen.last.length; k++) moved = Math.max(moved, Math.abs(seen.last[k] - seen.first[k]));
      for (let d = 0; d < seen.dancers; d++) {
        for (let j = 0; j < joints; j++) {
          const [x, y] = stage.project(joint(d, j));
          if (x >= 0 && y >= 0 && x < canvas.width && y < canvas.height) inside += 1;
        }
      }
    }
    const { connected, started, ended, error, frames, expected, dancers, gaps } = seen;
    return { connected, started, ended, error, frames, expected, dancers, gaps, moved, heads,
      audio_time: audio.currentTime,
      inside: seen.dancers ? inside / (seen.dancers * joints) : 0, errors };
  };
  window.choreo = { state, errors };

  const q = new URLSearchParams(location.search);
  if (q.get('dancers')) dancersInput.value = q.get('dancers');
  if (q.get('seconds')) secondsInput.value = q.get('seconds');
  if (q.get('from')) fromInput.value = q.get('from');
  if (q.get('song') === 'sample') sampleSong().then(start).catch((e) => errors.push(String(e)));
})();
