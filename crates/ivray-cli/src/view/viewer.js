// The page of `ivray view`: keeps the camera (eye, look-at point, up, field of view), moves it
// with the mouse as the examiner viewer of Inventor did (orbit about the look-at point, pan,
// dolly), and asks the server's /render for images of it, one request at a time.
//
// Refinement: every change of view or settings bumps `gen`. While the mouse moves, the page
// asks for a small 1-sample image of the newest camera whenever the previous answer is in;
// once the camera rests it asks for full-size images with 1, 4, 16, … samples up to the
// chosen count. An answer for an older generation is dropped, and no request for it is sent
// again, so a new camera abandons the old one's refinement and requests never pile up.
'use strict';

(function () {
  const $ = (id) => document.getElementById(id);
  const area = $('view-area');
  const img = $('view');
  const status = $('status');

  // --- small vector helpers (arrays of three numbers) ---
  const add = (a, b) => [a[0] + b[0], a[1] + b[1], a[2] + b[2]];
  const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
  const scale = (a, s) => [a[0] * s, a[1] * s, a[2] * s];
  const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
  const cross = (a, b) => [
    a[1] * b[2] - a[2] * b[1],
    a[2] * b[0] - a[0] * b[2],
    a[0] * b[1] - a[1] * b[0],
  ];
  const length = (a) => Math.sqrt(dot(a, a));
  const normalize = (a) => {
    const l = length(a);
    return l > 0 ? scale(a, 1 / l) : a;
  };
  // Rotation of v by `angle` radians about the unit axis k (Rodrigues' formula).
  const rotate = (v, k, angle) => {
    const c = Math.cos(angle);
    const s = Math.sin(angle);
    return add(add(scale(v, c), scale(cross(k, v), s)), scale(k, dot(k, v) * (1 - c)));
  };

  // Seven significant digits: what an f32 holds. The page sends the camera as these strings
  // and "copy camera" shows the same ones, so the copied flags reproduce the image exactly.
  const num = (x) => String(Number(x.toPrecision(7)));
  const vec = (v) => v.map(num).join(',');

  let scene = null; // the server's /scene answer
  let cam = null; // {eye, look, up, fov}
  // Until the user moves, the requests name no camera, so the server renders the camera
  // `ivray render` would use (the file's own, orthographic included) exactly.
  let initialView = true;
  let gen = 0;
  let moving = false;
  let dragging = null; // {mode: 'orbit' | 'pan', x, y, id}
  let restTimer = 0;
  let inFlight = false;
  let failedGen = -1;
  let previewShown = -1; // the generation whose preview is on screen
  let ladderStep = 0; // index into the ladder of the current generation
  let lastFull = null; // {url, w, h, spp, shading} of the last full-size image shown
  let imgUrl = null;

  function renderSize() {
    const w = Math.max(1, Math.min(scene.max_side, Math.round(area.clientWidth)));
    const h = Math.max(1, Math.min(scene.max_side, Math.round(area.clientHeight)));
    return [w, h];
  }

  // 1, 4, 16, … up to the chosen count, within the server's sample limit for this size.
  function ladder(w, h) {
    const max = Number($('samples').value) || 1;
    const steps = [];
    for (let s = 1; s <= Math.min(max, scene.max_spp); s *= 4) {
      if (s > 1 && w * h * s > scene.max_samples) break;
      steps.push(s);
    }
    return steps;
  }

  function queryFor(w, h, spp) {
    const p = new URLSearchParams({
      width: String(w),
      height: String(h),
      spp: String(spp),
      shading: $('shading').value,
    });
    if (!initialView) {
      p.set('eye', vec(cam.eye));
      p.set('look-at', vec(cam.look));
      p.set('up', vec(cam.up));
      p.set('fov', num(cam.fov));
    }
    return 'render?' + p.toString();
  }

  // The next image to ask for, or null when the current generation is done.
  function nextJob() {
    if (!scene || failedGen === gen) return null;
    const [w, h] = renderSize();
    if (moving) {
      if (previewShown === gen) return null;
      // About 20 000 pixels: fast enough to follow the mouse on two cores.
      const f = Math.max(1, Math.sqrt((w * h) / 20000));
      const pw = Math.max(1, Math.round(w / f));
      const ph = Math.max(1, Math.round(h / f));
      return { gen, w: pw, h: ph, spp: 1, preview: true };
    }
    const steps = ladder(w, h);
    if (ladderStep >= steps.length) return null;
    return { gen, w, h, spp: steps[ladderStep], preview: false };
  }

  function pump() {
    if (inFlight) return;
    const job = nextJob();
    if (!job) {
      if (!moving && failedGen !== gen && scene) setState('done');
      return;
    }
    inFlight = true;
    setState(job.preview ? 'moving' : 'refining');
    const shading = $('shading').value;
    fetch(queryFor(job.w, job.h, job.spp), { cache: 'no-store' })
      .then(async (r) => {
        if (r.status === 409) return null; // superseded by another request (another tab)
        if (!r.ok) throw new Error(`${r.status}: ${(await r.text()).trim()}`);
        const blob = await r.blob();
        return {
          blob,
          spp: Number(r.headers.get('X-Ivray-Spp')) || job.spp,
          ms: Number(r.headers.get('X-Ivray-Render-Ms')) || 0,
        };
      })
      .then((res) => {
        inFlight = false;
        if (res && job.gen === gen) {
          show(job, res, shading);
          if (job.preview) previewShown = gen;
          else ladderStep += 1;
        }
        if (!res && job.gen === gen) {
          setTimeout(pump, 100);
          return;
        }
        pump();
      })
      .catch((err) => {
        inFlight = false;
        if (job.gen === gen) {
          failedGen = gen;
          $('error').textContent = String(err.message || err);
          setState('error');
        }
        pump();
      });
  }

  // Every image shown, oldest first (for the browser test and a curious console).
  const frames = [];
  window.ivrayFrames = frames;

  function show(job, res, shading) {
    frames.push({ gen: job.gen, w: job.w, h: job.h, spp: res.spp, preview: job.preview, ms: res.ms });
    const url = URL.createObjectURL(res.blob);
    const before = [imgUrl, lastFull && lastFull.url];
    imgUrl = url;
    img.src = url;
    if (!job.preview) {
      lastFull = { url, w: job.w, h: job.h, spp: res.spp, shading };
      const save = $('save');
      save.href = url;
      save.setAttribute('aria-disabled', 'false');
    }
    // Keep the image on screen and the one "save PNG" offers; let the others go.
    const saved = lastFull ? lastFull.url : null;
    for (const u of new Set(before)) {
      if (u && u !== imgUrl && u !== saved) URL.revokeObjectURL(u);
    }
    $('error').textContent = '';
    status.dataset.spp = String(res.spp);
    status.dataset.width = String(job.w);
    status.dataset.height = String(job.h);
    status.dataset.gen = String(job.gen);
    status.textContent = `${shading} · ${res.spp} spp · ${job.w}×${job.h}` +
      ` · ${res.ms.toFixed(0)} ms${job.preview ? ' (moving)' : ''}`;
  }

  function setState(s) {
    status.dataset.state = s;
  }

  function showCamera() {
    $('camera').textContent =
      `eye ${vec(cam.eye)}  look-at ${vec(cam.look)}  up ${vec(cam.up)}  fov ${num(cam.fov)}°` +
      (initialView && scene.camera.orthographic ? ' (file camera: orthographic)' : '');
  }

  // Something changed: a new generation. `motion` says the camera moves (small frames until
  // it rests); a settings change refines at full size straight away.
  function changed(motion) {
    gen += 1;
    ladderStep = 0;
    failedGen = -1;
    if (motion) {
      moving = true;
      scheduleRest();
    }
    showCamera();
    pump();
  }

  // The camera rests once neither a drag nor the wheel has moved it for a moment.
  function scheduleRest() {
    clearTimeout(restTimer);
    restTimer = setTimeout(() => {
      if (!dragging) {
        moving = false;
        pump();
      }
    }, 250);
  }

  function frame() {
    const f = normalize(sub(cam.look, cam.eye));
    const r = normalize(cross(f, cam.up));
    const u = normalize(cross(r, f));
    return { f, r, u, dist: length(sub(cam.look, cam.eye)) };
  }

  // Turn the eye about the look-at point: horizontal drags about the camera's up axis,
  // vertical ones about its right axis, carrying `up` along (a free trackball, no pole).
  function orbit(dx, dy) {
    const rate = Math.PI / Math.max(1, Math.min(area.clientWidth, area.clientHeight));
    const { r, u } = frame();
    let offset = sub(cam.eye, cam.look);
    offset = rotate(offset, u, -dx * rate);
    const r2 = normalize(rotate(r, u, -dx * rate));
    offset = rotate(offset, r2, -dy * rate);
    const up = rotate(u, r2, -dy * rate);
    cam.eye = add(cam.look, offset);
    cam.up = normalize(up);
  }

  // Move eye and look-at point together so that the point under the mouse follows it.
  function pan(dx, dy) {
    const { r, u, dist } = frame();
    const perPixel = (2 * dist * Math.tan((cam.fov * Math.PI) / 360)) / Math.max(1, area.clientHeight);
    const move = add(scale(r, -dx * perPixel), scale(u, dy * perPixel));
    cam.eye = add(cam.eye, move);
    cam.look = add(cam.look, move);
  }

  function dolly(deltaPixels) {
    const { f, dist } = frame();
    const minDist = Math.max(scene.radius * 1e-3, 1e-6);
    const d = Math.max(minDist, dist * Math.exp(deltaPixels * 0.002));
    cam.eye = sub(cam.look, scale(f, d));
  }

  area.addEventListener('pointerdown', (e) => {
    if (!cam) return;
    const mode = e.button === 1 || (e.button === 0 && e.shiftKey) ? 'pan' : e.button === 0 ? 'orbit' : null;
    if (!mode) return;
    e.preventDefault();
    dragging = { mode, x: e.clientX, y: e.clientY, id: e.pointerId };
    area.setPointerCapture(e.pointerId);
    area.classList.add('dragging');
  });
  area.addEventListener('pointermove', (e) => {
    if (!dragging || e.pointerId !== dragging.id) return;
    const dx = e.clientX - dragging.x;
    const dy = e.clientY - dragging.y;
    if (dx === 0 && dy === 0) return;
    dragging.x = e.clientX;
    dragging.y = e.clientY;
    if (dragging.mode === 'orbit') orbit(dx, dy);
    else pan(dx, dy);
    initialView = false;
    changed(true);
  });
  const endDrag = (e) => {
    if (!dragging || e.pointerId !== dragging.id) return;
    dragging = null;
    area.classList.remove('dragging');
    scheduleRest();
  };
  area.addEventListener('pointerup', endDrag);
  area.addEventListener('pointercancel', endDrag);
  area.addEventListener('wheel', (e) => {
    if (!cam) return;
    e.preventDefault();
    const unit = e.deltaMode === 1 ? 16 : e.deltaMode === 2 ? area.clientHeight : 1;
    dolly(e.deltaY * unit);
    initialView = false;
    changed(true);
  }, { passive: false });
  area.addEventListener('auxclick', (e) => e.preventDefault());

  $('shading').addEventListener('change', () => changed(false));
  $('samples').addEventListener('change', () => changed(false));
  $('reset').addEventListener('click', () => {
    setCamera(scene.camera);
    initialView = true;
    changed(false);
  });
  // A new size of the view area (window, toolbar wrapping) renders anew at that size.
  let resizeTimer = 0;
  let areaSize = '';
  new ResizeObserver(() => {
    const size = `${area.clientWidth}x${area.clientHeight}`;
    if (size === areaSize) return;
    areaSize = size;
    clearTimeout(resizeTimer);
    resizeTimer = setTimeout(() => { if (scene) changed(false); }, 150);
  }).observe(area);

  // --- copy camera ---

  // The unit quaternion of a rotation matrix given by its columns (Shepperd's method).
  function quatFromBasis(x, y, z) {
    const m00 = x[0], m11 = y[1], m22 = z[2];
    const tr = m00 + m11 + m22;
    let q;
    if (tr > 0) {
      const s = Math.sqrt(tr + 1) * 2;
      q = [(y[2] - z[1]) / s, (z[0] - x[2]) / s, (x[1] - y[0]) / s, s / 4];
    } else if (m00 > m11 && m00 > m22) {
      const s = Math.sqrt(1 + m00 - m11 - m22) * 2;
      q = [s / 4, (y[0] + x[1]) / s, (z[0] + x[2]) / s, (y[2] - z[1]) / s];
    } else if (m11 > m22) {
      const s = Math.sqrt(1 + m11 - m00 - m22) * 2;
      q = [(y[0] + x[1]) / s, s / 4, (z[1] + y[2]) / s, (z[0] - x[2]) / s];
    } else {
      const s = Math.sqrt(1 + m22 - m00 - m11) * 2;
      q = [(z[0] + x[2]) / s, (z[1] + y[2]) / s, s / 4, (x[1] - y[0]) / s];
    }
    const l = Math.hypot(q[0], q[1], q[2], q[3]);
    return q.map((c) => c / l);
  }

  // An Inventor camera looks along its local −z with +y up: its orientation maps the
  // local axes onto right, up and back.
  function perspectiveCameraNode() {
    const { f, r, u, dist } = frame();
    let [qx, qy, qz, qw] = quatFromBasis(r, u, scale(f, -1));
    if (qw < 0) [qx, qy, qz, qw] = [-qx, -qy, -qz, -qw];
    const angle = 2 * Math.acos(Math.min(1, qw));
    const s = Math.sqrt(Math.max(0, 1 - qw * qw));
    const axis = s > 1e-6 ? [qx / s, qy / s, qz / s] : [0, 0, 1];
    return [
      'PerspectiveCamera {',
      `  position ${cam.eye.map(num).join(' ')}`,
      `  orientation ${axis.map(num).join(' ')}  ${num(angle)}`,
      `  focalDistance ${num(dist)}`,
      `  heightAngle ${num((cam.fov * Math.PI) / 180)}`,
      '}',
    ].join('\n');
  }

  function cameraFlags() {
    const [w, h] = lastFull ? [lastFull.w, lastFull.h] : renderSize();
    const spp = lastFull ? lastFull.spp : 1;
    const shading = $('shading').value;
    const sceneArg = /^[\w./-]+$/.test(scene.scene) ? scene.scene : `'${scene.scene.replace(/'/g, "'\\''")}'`;
    return `ivray render ${sceneArg} --size ${w}x${h} -s ${shading} --spp ${spp} ` +
      `--eye ${vec(cam.eye)} --look-at ${vec(cam.look)} --up ${vec(cam.up)} --fov ${num(cam.fov)} -o view.png`;
  }

  $('copy').addEventListener('click', () => {
    const flags = cameraFlags();
    const node = perspectiveCameraNode();
    $('camera-flags').textContent = flags;
    $('camera-node').textContent = node;
    $('camera-panel').hidden = false;
    const note = $('copy-note');
    const what = flags + '\n\n' + node + '\n';
    const done = () => { note.textContent = 'Copied to the clipboard: the command and the camera node.'; };
    const failed = () => { note.textContent = 'Select and copy (the clipboard was not available):'; };
    if (navigator.clipboard && navigator.clipboard.writeText) {
      navigator.clipboard.writeText(what).then(done, failed);
    } else {
      failed();
    }
  });
  $('close-panel').addEventListener('click', () => { $('camera-panel').hidden = true; });

  function setCamera(c) {
    cam = { eye: c.eye.slice(), look: c.look_at.slice(), up: c.up.slice(), fov: c.fov };
  }

  // --- start ---
  const aspect = Math.max(1, area.clientWidth) / Math.max(1, area.clientHeight);
  fetch('scene?aspect=' + encodeURIComponent(num(aspect)), { cache: 'no-store' })
    .then(async (r) => {
      if (!r.ok) throw new Error(`${r.status}: ${(await r.text()).trim()}`);
      return r.json();
    })
    .then((s) => {
      scene = s;
      document.title = `ivray view: ${s.scene}`;
      $('scene-name').textContent = s.scene;
      const base = s.scene.split('/').pop().replace(/\.[^.]*$/, '') || 'view';
      $('save').setAttribute('download', `${base}.png`);
      const select = $('shading');
      for (const name of s.shadings) {
        const o = document.createElement('option');
        o.value = name;
        o.textContent = name;
        select.appendChild(o);
      }
      // `?shading=NAME&samples=N` in the page's address picks the menus' first choices.
      const params = new URLSearchParams(location.search);
      for (const [key, id] of [['shading', 'shading'], ['samples', 'samples']]) {
        const want = params.get(key);
        const menu = $(id);
        if (want && [...menu.options].some((o) => o.value === want)) menu.value = want;
      }
      setCamera(s.camera);
      changed(false);
    })
    .catch((err) => {
      $('error').textContent = 'cannot load the scene: ' + String(err.message || err);
      setState('error');
    });
}());
