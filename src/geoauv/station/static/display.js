// What the drawing worker does (display-worker.js), or the page itself where OffscreenCanvas
// is missing: the 3-D view (view3d.js) and the 2-D instruments (instruments.js), drawn on the
// worker's animation frames, only after a change, at most once a frame (the plot 10 times a
// second), so that drawing, software-rendered on a machine without a GPU, never holds up the
// page's main thread (command timer, WebSocket, readouts). Messages:
//   {type: "init", canvases: {scene, horizon, compass, depth, plot}, dims: [L, B, H] m,
//    width, height}                            {type: "size", width, height} (the 3-D view)
//   {type: "camera", azimuth, elevation, distance} (rad, rad, m)
//   {type: "pose", estimate: {roll, pitch, yaw, depth}, truth: {roll, pitch, yaw} | null,
//    arrived: ms (the station's arrival stamp of that telemetry)}
// Reply once a second: {type: "frames", frames, ages, renderer, antialias, error}: frames
// drawn so far; the age (ms) of each pose drawn since: wall clock once its frame's drawing
// calls have returned, minus its arrival stamp; the WebGL implementation; multisampling on or
// off; why the 3-D view could not start, if it could not.
import { compass, depthBar, horizon, plot, wrap180 } from "./instruments.js";
import { View3D } from "./view3d.js";

const wallMs = () => performance.timeOrigin + performance.now();
const later = typeof requestAnimationFrame === "function" ? requestAnimationFrame
  : (f) => setTimeout(() => f(performance.now()), 16);
const history = [];  // [t s, roll, pitch, yaw] of the last 20 s, one row a pose
let view = null, canvases = {}, reply = () => {};
let pending = false, frames = 0, ages = [], arrived = null, estimate = null, lastPlot = 0;

function draw(now) {
  pending = false;
  if (estimate) {
    horizon(canvases.horizon, estimate.roll, estimate.pitch);
    compass(canvases.compass, wrap180(estimate.yaw));
    depthBar(canvases.depth, estimate.depth);
    if (now - lastPlot > 100) { lastPlot = now; plot(canvases.plot, history); }
  }
  view?.draw();
  frames += 1;
  if (arrived !== null) { ages.push(wallMs() - arrived); arrived = null; }
}

function remember(o) {
  const t = performance.now() / 1000;
  history.push([t, o.roll, o.pitch, o.yaw]);
  while (history[0][0] < t - 20) history.shift();
}

function start(msg) {  // the instruments draw even where WebGL cannot (the error is reported)
  canvases = msg.canvases;
  let error;
  try { view = new View3D(canvases.scene, msg.dims); } catch (e) { error = `3-D view: ${e.message}`; }
  setInterval(() => {
    reply({ type: "frames", frames, ages, renderer: view?.renderer_name ?? "none",
            antialias: view?.antialias ?? false, error });
    ages = [];
  }, 1000);
}

export function handle(msg, send) {
  if (msg.type === "init") { reply = send; start(msg); }
  if (msg.type === "init" || msg.type === "size") view?.size(msg.width, msg.height);
  else if (msg.type === "camera") view?.look(msg);
  else if (msg.type === "pose") {
    estimate = msg.estimate; remember(estimate);
    view?.pose(estimate, msg.truth);
    arrived = msg.arrived ?? arrived;
  }
  if (!pending) { pending = true; later(draw); }
}
