// The smplmocap motion player: the body's .glb played by three.js, the capture's skeleton as an
// overlay, a floor grid, a HUD and play / pause / slider / speed / loop controls.
//
// No pose is computed here: the body moves by the glTF animation (AnimationMixer), the skeleton
// overlay's points come per frame from Python. The loader (smplmocap/player/__init__.py)
// rewrites the "smplmocap:NAME" specifiers to the blob URLs of the shipped modules.
import * as THREE from "smplmocap:three";
import { GLTFLoader } from "smplmocap:GLTFLoader";
import { OrbitControls } from "smplmocap:OrbitControls";

const SPEEDS = [0.125, 0.25, 0.5, 1, 2, 4, 8];
const BAR_GREY = [0.5, 0.52, 0.55];

function srgb(c) {
  return new THREE.Color().setRGB(c[0], c[1], c[2], THREE.SRGBColorSpace);
}

function bytes(b64) {
  const bin = atob(b64);
  const out = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
  return out;
}

function el(tag, attrs, parent) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) {
    if (k === "text") e.textContent = v;
    else e.setAttribute(k, v);
  }
  if (parent) parent.appendChild(e);
  return e;
}

function parseGlb(buffer) {
  return new Promise((resolve, reject) => new GLTFLoader().parse(buffer, "", resolve, reject));
}

// (F, B, 3) skeleton points as one Float32Array, from the root (F, 3) float32 and the offsets
// from it, int16 millimetres (or float32 metres)
function skeletonPoints(s, frames) {
  const root = new Float32Array(bytes(s.root).buffer);
  const n = frames * s.bones * 3;
  const out = new Float32Array(n);
  const rel = s.rel_mm ? new Int16Array(bytes(s.rel_mm).buffer) : new Float32Array(bytes(s.rel).buffer);
  const k = s.rel_mm ? 0.001 : 1.0;
  for (let f = 0; f < frames; f++) {
    for (let b = 0; b < s.bones; b++) {
      for (let c = 0; c < 3; c++) {
        const i = (f * s.bones + b) * 3 + c;
        out[i] = root[f * 3 + c] + k * rel[i];
      }
    }
  }
  return out;
}

function floorGrid(floor, colors) {
  const group = new THREE.Group();
  const half = Math.ceil(floor.half);
  const cx = Math.round(floor.center[0]);
  const cz = Math.round(floor.center[2]);
  const plane = new THREE.Mesh(
    new THREE.PlaneGeometry(2 * half, 2 * half),
    new THREE.MeshBasicMaterial({ color: srgb(colors.floor) }),
  );
  plane.rotation.x = -Math.PI / 2;
  plane.position.set(cx, floor.y - 0.002, cz);
  group.add(plane);
  const grey = srgb(BAR_GREY);
  const fine = new THREE.GridHelper(2 * half, 8 * half, grey, grey);
  fine.material.transparent = true;
  fine.material.opacity = 0.35;
  const major = new THREE.GridHelper(2 * half, 2 * half, grey, grey);
  major.material.transparent = true;
  major.material.opacity = 0.8;
  for (const g of [fine, major]) {
    g.position.set(cx, floor.y, cz);
    group.add(g);
  }
  return group;
}

// a soft dark disc on the floor under the body, as a contact cue
function contactShadow(floorY) {
  const c = document.createElement("canvas");
  c.width = c.height = 64;
  const g = c.getContext("2d");
  const grad = g.createRadialGradient(32, 32, 0, 32, 32, 32);
  grad.addColorStop(0, "rgba(0,0,0,0.30)");
  grad.addColorStop(1, "rgba(0,0,0,0)");
  g.fillStyle = grad;
  g.fillRect(0, 0, 64, 64);
  const disc = new THREE.Mesh(
    new THREE.PlaneGeometry(0.8, 0.8),
    new THREE.MeshBasicMaterial({ map: new THREE.CanvasTexture(c), transparent: true, depthWrite: false }),
  );
  disc.rotation.x = -Math.PI / 2;
  disc.position.y = floorY + 0.001;
  return disc;
}

export async function start(root, data) {
  const opts = data.options || {};
  const F = data.num_frames;
  const fps = data.fps;
  const last = Math.max(F - 1, 0);
  const view = root.querySelector(".smp-view");
  const hud = root.querySelector(".smp-hud");
  view.tabIndex = 0;

  // --- renderer, scene, camera ---------------------------------------------------------------
  const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  renderer.outputColorSpace = THREE.SRGBColorSpace;
  view.insertBefore(renderer.domElement, hud);
  const size = () => [Math.max(view.clientWidth, 16), Math.max(view.clientHeight, 16)];
  const [w0, h0] = size();
  renderer.setSize(w0, h0);

  const scene = new THREE.Scene();
  scene.background = srgb(data.colors.background);
  const cam = data.camera;
  const camera = new THREE.PerspectiveCamera(cam.fov, w0 / h0, cam.near, cam.far);
  camera.position.fromArray(cam.position);
  camera.lookAt(new THREE.Vector3().fromArray(cam.target));
  scene.add(camera);
  const controls = new OrbitControls(camera, renderer.domElement);
  controls.target.fromArray(cam.target);
  controls.update();

  // lights as the project's window draws them: a key light from the camera's upper left, a
  // fixed fill light, and a sky/ground ambient
  scene.add(new THREE.HemisphereLight(0xffffff, 0x777777, 1.4));
  const key = new THREE.DirectionalLight(0xffffff, 2.2);
  key.position.set(-0.45, 0.8, 0.55);
  camera.add(key);
  camera.add(key.target); // the light shines from that camera-relative corner to the camera
  const fill = new THREE.DirectionalLight(0xffffff, 0.7);
  fill.position.set(-0.6, 0.35, -0.5);
  scene.add(fill);

  scene.add(floorGrid(data.floor, data.colors));
  // the floor fades into the background far from the camera, as in the project's renders
  const dist = new THREE.Vector3().fromArray(cam.position).distanceTo(new THREE.Vector3().fromArray(cam.target));
  scene.fog = new THREE.Fog(srgb(data.colors.background), dist * 1.2, dist * 1.2 + data.floor.half * 1.2);

  // --- the body ------------------------------------------------------------------------------
  let body = null;
  let pelvis = null;
  let shadow = null;
  let action = null;
  let mixer = null;
  if (data.glb) {
    const raw = bytes(data.glb);
    const gltf = await parseGlb(raw.buffer.slice(raw.byteOffset, raw.byteOffset + raw.byteLength));
    body = gltf.scene;
    body.traverse((o) => {
      if (o.isMesh) {
        o.material = new THREE.MeshStandardMaterial({
          color: srgb(data.colors.body), roughness: 0.8, metalness: 0.0, side: THREE.DoubleSide, fog: false,
        });
        o.frustumCulled = false; // the rest pose's bounds do not follow the animation
      }
    });
    scene.add(body);
    pelvis = body.getObjectByName("pelvis") || null; // the skin's root joint node
    if (pelvis) {
      shadow = contactShadow(data.floor.y);
      scene.add(shadow);
    }
    if (gltf.animations.length) {
      mixer = new THREE.AnimationMixer(body);
      action = mixer.clipAction(gltf.animations[0]);
      action.play();
    }
  }

  // --- the skeleton overlay ------------------------------------------------------------------
  let skel = null;
  let skelPoints = null;
  const s = data.skeleton;
  if (s) {
    skelPoints = skeletonPoints(s, F);
    const pairs = [];
    s.parents.forEach((p, b) => { if (p >= 0) pairs.push([p, b]); });
    const lines = new THREE.BufferGeometry();
    lines.setAttribute("position", new THREE.BufferAttribute(new Float32Array(pairs.length * 6), 3));
    const joints = new THREE.BufferGeometry();
    joints.setAttribute("position", new THREE.BufferAttribute(new Float32Array(s.bones * 3), 3));
    const color = srgb(data.colors.skeleton);
    const over = { depthTest: false, depthWrite: false, transparent: true, fog: false };
    skel = new THREE.Group();
    const lineObj = new THREE.LineSegments(lines, new THREE.LineBasicMaterial({ color, ...over }));
    const pointObj = new THREE.Points(joints, new THREE.PointsMaterial({ color, size: 5, sizeAttenuation: false, ...over }));
    for (const o of [lineObj, pointObj]) {
      o.frustumCulled = false;
      o.renderOrder = 10;
      skel.add(o);
    }
    skel.userData = { pairs, lines, joints };
    skel.visible = opts.skeleton !== undefined ? !!opts.skeleton : !body;
    scene.add(skel);
  }

  // --- controls bar --------------------------------------------------------------------------
  const bar = el("div", { class: "smp-bar" }, root);
  const playBtn = el("button", { type: "button", class: "smp-play", text: "Play" }, bar);
  const slider = el("input", { type: "range", min: "0", max: String(last), step: "1", value: "0", class: "smp-slider", "aria-label": "frame" }, bar);
  const frameLabel = el("span", { class: "smp-frame" }, bar);
  const speedSel = el("select", { class: "smp-speed", "aria-label": "speed" }, bar);
  for (const v of SPEEDS) el("option", { value: String(v), text: `x${v}` }, speedSel);
  const check = (label, cls, on, enabled) => {
    const l = el("label", {}, bar);
    const c = el("input", { type: "checkbox", class: cls }, l);
    c.checked = on;
    c.disabled = !enabled;
    l.appendChild(document.createTextNode(" " + label));
    return c;
  };
  const loopBox = check("loop", "smp-loop", opts.loop !== false, true);
  const skelBox = check("skeleton", "smp-skeleton", !!(skel && skel.visible), !!skel);
  const bodyBox = check("body", "smp-body", !!body, !!body);
  const resetBtn = el("button", { type: "button", class: "smp-reset", text: "Reset view" }, bar);

  // --- state ---------------------------------------------------------------------------------
  const st = { t: 0, playing: false, speed: Number(opts.speed) || 1, loop: opts.loop !== false, dirty: true };
  if (!SPEEDS.includes(st.speed)) el("option", { value: String(st.speed), text: `x${st.speed}` }, speedSel);
  speedSel.value = String(st.speed);
  const frameOf = (t) => Math.min(Math.max(Math.round(t * fps), 0), last);
  const duration = last / fps;

  function apply() {
    const k = frameOf(st.t);
    if (action) {
      action.time = Math.min(st.t, action.getClip().duration);
      mixer.update(0);
    }
    if (shadow) { // under the pelvis as the animation placed it (read back, not computed)
      body.updateMatrixWorld(true);
      const p = pelvis.getWorldPosition(new THREE.Vector3());
      shadow.position.x = p.x;
      shadow.position.z = p.z;
      shadow.visible = body.visible;
    }
    if (skel && skel.visible) {
      const { pairs, lines, joints } = skel.userData;
      const pos = lines.attributes.position.array;
      const base = k * s.bones * 3;
      pairs.forEach(([p, b], i) => {
        for (let c = 0; c < 3; c++) {
          pos[i * 6 + c] = skelPoints[base + p * 3 + c];
          pos[i * 6 + 3 + c] = skelPoints[base + b * 3 + c];
        }
      });
      lines.attributes.position.needsUpdate = true;
      joints.attributes.position.array.set(skelPoints.subarray(base, base + s.bones * 3));
      joints.attributes.position.needsUpdate = true;
    }
    slider.value = String(k);
    frameLabel.textContent = `${k + 1} / ${F}`;
    playBtn.textContent = st.playing ? "Pause" : "Play";
    const flags = [st.playing ? "" : "paused", st.loop ? "loop" : ""].filter(Boolean).join(" ");
    const lines = [
      `${data.title} | ${data.body}`,
      `frame ${k + 1}/${F}   ${(k / fps).toFixed(2)} s / ${(F / fps).toFixed(2)} s   speed x${st.speed}   ${flags}`,
    ];
    if (data.capture_fps && Math.abs(data.capture_fps - fps) > 1e-6) {
      lines.push(`played at ${fps} fps (captured at ${data.capture_fps} Hz)`);
    }
    for (const n of data.notes) lines.push(n);
    hud.textContent = lines.join("\n");
    st.dirty = true;
  }

  function setFrame(n) {
    st.t = Math.min(Math.max(Number(n) || 0, 0), last) / fps;
    apply();
  }
  function play() {
    if (st.t >= duration && !st.loop) st.t = 0;
    st.playing = F > 1;
    apply();
  }
  function pause() {
    st.playing = false;
    apply();
  }

  playBtn.addEventListener("click", () => (st.playing ? pause() : play()));
  slider.addEventListener("input", () => { st.playing = false; setFrame(Number(slider.value)); });
  speedSel.addEventListener("change", () => { st.speed = Number(speedSel.value); apply(); });
  loopBox.addEventListener("change", () => { st.loop = loopBox.checked; apply(); });
  skelBox.addEventListener("change", () => { if (skel) skel.visible = skelBox.checked; apply(); });
  bodyBox.addEventListener("change", () => { if (body) body.visible = bodyBox.checked; apply(); });
  resetBtn.addEventListener("click", () => {
    camera.position.fromArray(cam.position);
    controls.target.fromArray(cam.target);
    controls.update();
    st.dirty = true;
  });
  view.addEventListener("keydown", (e) => {
    const k = frameOf(st.t);
    if (e.key === " ") { st.playing ? pause() : play(); }
    else if (e.key === "ArrowRight" || e.key === ".") { pause(); setFrame(k + (e.shiftKey ? 10 : 1)); }
    else if (e.key === "ArrowLeft" || e.key === ",") { pause(); setFrame(k - (e.shiftKey ? 10 : 1)); }
    else if (e.key === "Home") { pause(); setFrame(0); }
    else if (e.key === "End") { pause(); setFrame(last); }
    else return;
    e.preventDefault();
  });
  controls.addEventListener("change", () => { st.dirty = true; });
  new ResizeObserver(() => {
    const [w, h] = size();
    renderer.setSize(w, h);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    st.dirty = true;
  }).observe(view);

  function draw() {
    renderer.render(scene, camera);
    st.dirty = false;
  }

  let before = null;
  function tick(now) {
    if (before !== null && st.playing) {
      st.t += ((now - before) / 1000) * st.speed;
      if (st.t > duration) {
        if (st.loop && duration > 0) st.t %= duration;
        else { st.t = duration; st.playing = false; }
      }
      apply();
    }
    before = now;
    if (st.dirty) draw();
    requestAnimationFrame(tick);
  }

  const api = {
    numFrames: F,
    fps,
    revision: THREE.REVISION,
    setFrame(n) { st.playing = false; setFrame(n); draw(); },
    frame: () => frameOf(st.t),
    time: () => st.t,
    play,
    pause,
    playing: () => st.playing,
    setSkeleton(on) { skelBox.checked = !!on; if (skel) skel.visible = !!on; apply(); draw(); },
    setBody(on) { bodyBox.checked = !!on; if (body) body.visible = !!on; apply(); draw(); },
    // the canvas as drawn now (PNG data URL), for tests and "save picture"
    snapshot() { draw(); return renderer.domElement.toDataURL("image/png"); },
    canvasSize: () => [renderer.domElement.width, renderer.domElement.height],
  };
  window.smplmocapPlayers = (window.smplmocapPlayers || []).concat([api]);
  window.smplmocapPlayer = api;

  setFrame(0);
  draw();
  if (opts.autoplay !== false) play();
  requestAnimationFrame(tick);
  root.dataset.state = "ready";
  return api;
}
