// The 3-D view of the station page (three.js): the estimated attitude (yellow hull, red bow
// cone) and the virtual vehicle's true attitude (green wireframe), orbit/zoom camera.
// It runs in a Web Worker on the page canvas's OffscreenCanvas (view3d-worker.js), so that
// WebGL, software-rendered on a machine without a GPU, never holds up the page's main thread
// (command timer, WebSocket, instruments); where OffscreenCanvas is missing the page runs the
// same code itself. One protocol either way, ``handle(msg, reply)``:
//   {type: "init", canvas, dims: [L, B, H] m, width, height}   {type: "size", width, height}
//   {type: "camera", azimuth, elevation, distance} (rad, rad, m)
//   {type: "pose", estimate: {roll, pitch, yaw}, truth: {...} | null, arrived: ms}
// and replies once a second {type: "frames", frames, ages, renderer, antialias} (frames drawn
// so far; the age, ms, of each pose drawn since: wall clock at the end of the draw call minus
// the station's arrival stamp; the WebGL implementation, multisampling on or off). A frame is
// drawn only after a change. Frames: NED body axes, zyx Euler angles in degrees; three.js is
// y-up, so a NED vector (n, e, d) is drawn at (e, -d, -n).
import * as THREE from "./vendor/three.module.min.js";

const M = new THREE.Matrix4().set(0, 1, 0, 0, 0, 0, -1, 0, -1, 0, 0, 0, 0, 0, 0, 1); // NED -> three
const MT = M.clone().transpose();
const later = typeof requestAnimationFrame === "function" ? requestAnimationFrame
  : (f) => setTimeout(f, 16);
const wallMs = () => performance.timeOrigin + performance.now();
let renderer = null, scene, camera, body, truthBody;
let about = {}, pending = false, frames = 0, ages = [], arrived = null, reply = () => {};

function glRenderer() {  // the WebGL implementation's name (SwiftShader, llvmpipe: software)
  const c = typeof OffscreenCanvas === "function" ? new OffscreenCanvas(1, 1)
    : document.createElement("canvas");
  const gl = c.getContext("webgl");
  if (!gl) return "none";
  const info = gl.getExtension("WEBGL_debug_renderer_info");
  const name = info ? gl.getParameter(info.UNMASKED_RENDERER_WEBGL) : gl.getParameter(gl.RENDERER);
  gl.getExtension("WEBGL_lose_context")?.loseContext();
  return String(name);
}

function makeVehicle(dims, color, wire) {
  const group = new THREE.Group();
  group.add(new THREE.Mesh(new THREE.BoxGeometry(dims[1], dims[2], dims[0]),  // NED (L, B, H)
    new THREE.MeshStandardMaterial({ color, wireframe: wire })));
  const bow = new THREE.Mesh(new THREE.ConeGeometry(0.02, 0.05, 12),
    new THREE.MeshStandardMaterial({ color: 0xe53935, wireframe: wire }));
  bow.rotation.x = -Math.PI / 2; bow.position.set(0, 0, -dims[0] / 2 - 0.025);  // fore = -z
  group.add(bow);
  group.matrixAutoUpdate = false;
  return group;
}

function pose(group, o) {  // R = Rz(psi) Ry(theta) Rx(phi), conjugated into three's axes
  const [f, t, p] = [o.roll, o.pitch, o.yaw].map((v) => (v * Math.PI) / 180);
  const r = new THREE.Matrix4().makeRotationFromEuler(new THREE.Euler(f, t, p, "ZYX"));
  group.matrix.copy(M).multiply(r).multiply(MT);
}

function init(msg) {
  const name = glRenderer();  // no GPU: no multisampling (costly in software)
  about = { renderer: name, antialias: !/swiftshader|llvmpipe|software|none/i.test(name) };
  renderer = new THREE.WebGLRenderer({ canvas: msg.canvas, antialias: about.antialias });
  scene = new THREE.Scene();
  scene.background = new THREE.Color(0x0b2a3c);
  camera = new THREE.PerspectiveCamera(45, 1, 0.01, 20);
  scene.add(new THREE.AmbientLight(0xffffff, 0.6));
  const light = new THREE.DirectionalLight(0xffffff, 1.2); light.position.set(1, 2, 1); scene.add(light);
  body = makeVehicle(msg.dims, 0xf2c14e, false); scene.add(body);
  truthBody = makeVehicle(msg.dims, 0x66bb6a, true); truthBody.visible = false; scene.add(truthBody);
  scene.add(new THREE.GridHelper(1, 10, 0x335566, 0x223344));
  setInterval(() => { reply({ type: "frames", frames, ages, ...about }); ages = []; }, 1000);
}

function draw() {
  pending = false;
  renderer.render(scene, camera);
  frames += 1;
  if (arrived !== null) { ages.push(wallMs() - arrived); arrived = null; }
}

export function handle(msg, send) {
  if (msg.type === "init") { reply = send; init(msg); }
  if (!renderer) return;
  if (msg.type === "init" || msg.type === "size") {
    renderer.setSize(msg.width, msg.height, false);
    camera.aspect = msg.width / Math.max(msg.height, 1); camera.updateProjectionMatrix();
  } else if (msg.type === "camera") {
    const { azimuth: a, elevation: e, distance: d } = msg;
    camera.position.set(d * Math.cos(e) * Math.sin(a), d * Math.sin(e), d * Math.cos(e) * Math.cos(a));
    camera.lookAt(0, 0, 0);
  } else if (msg.type === "pose") {
    pose(body, msg.estimate);
    truthBody.visible = !!msg.truth;
    if (msg.truth) pose(truthBody, msg.truth);
    arrived = msg.arrived ?? arrived;
  }
  if (!pending) { pending = true; later(draw); }
}
