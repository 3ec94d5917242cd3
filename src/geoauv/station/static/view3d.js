// The 3-D view of the station page (three.js): the estimated attitude (yellow hull, red bow
// cone) and the virtual vehicle's true attitude (green wireframe), orbit/zoom camera.
// Frames: NED body axes, zyx Euler angles in degrees; three.js is y-up, so a NED vector
// (n, e, d) is drawn at (e, -d, -n). Used by display.js (in the drawing worker).
import * as THREE from "./vendor/three.module.min.js";

const M = new THREE.Matrix4().set(0, 1, 0, 0, 0, 0, -1, 0, -1, 0, 0, 0, 0, 0, 0, 1); // NED -> three
const MT = M.clone().transpose();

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

export class View3D {
  constructor(canvas, dims) {  // canvas: an OffscreenCanvas or a page canvas; dims [L, B, H] m
    this.renderer_name = glRenderer();  // no GPU: no multisampling (costly in software)
    this.antialias = !/swiftshader|llvmpipe|software|none/i.test(this.renderer_name);
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: this.antialias });
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x0b2a3c);
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.01, 20);
    this.scene.add(new THREE.AmbientLight(0xffffff, 0.6));
    const light = new THREE.DirectionalLight(0xffffff, 1.2); light.position.set(1, 2, 1);
    this.scene.add(light);
    this.body = makeVehicle(dims, 0xf2c14e, false); this.scene.add(this.body);
    this.truth = makeVehicle(dims, 0x66bb6a, true); this.truth.visible = false;
    this.scene.add(this.truth);
    this.scene.add(new THREE.GridHelper(1, 10, 0x335566, 0x223344));
  }
  size(width, height) {
    this.renderer.setSize(width, height, false);
    this.camera.aspect = width / Math.max(height, 1); this.camera.updateProjectionMatrix();
  }
  look({ azimuth: a, elevation: e, distance: d }) {  // rad, rad, m; from the origin
    this.camera.position.set(d * Math.cos(e) * Math.sin(a), d * Math.sin(e), d * Math.cos(e) * Math.cos(a));
    this.camera.lookAt(0, 0, 0);
  }
  pose(estimate, truth) {
    pose(this.body, estimate);
    this.truth.visible = !!truth;
    if (truth) pose(this.truth, truth);
  }
  draw() { this.renderer.render(this.scene, this.camera); }
}
