// geoauv ground station page: gamepad/keyboard -> maneuver (Table 6) or wrench (proportional)
// commands at a fixed rate while armed; telemetry -> 3-D vehicle, instruments, plots.
// Frames: NED body axes (x fore, y starboard, z keel), zyx Euler angles in degrees, shown in
// -180..180. The main thread keeps its time for the command timer and the WebSocket: a message
// only stores the newest state; animation frames (at most FPS a second) update the readouts
// that changed and post the newest pose to the drawing worker (display.js), which draws the
// 3-D view and the instruments on its own thread.
import { wrap180 } from "./instruments.js";

const query = new URLSearchParams(location.search);
const RATE_HZ = Number(query.get("rate") || 20);  // command rate
const FPS = Number(query.get("fps") || 30);  // instruments and 3-D view, frames a second at most
const LOST_S = 0.5;  // no telemetry / no station message for this long: lost (page timer)
const BACKOFF_MS = [250, 500, 1000, 2000];  // reconnection to the station
const STOP_BUTTON = 8, ARM_BUTTON = 9;  // W3C standard: Back/Select, Start
const KEEP = 20000;  // latency samples kept (for the benchmark)
const UNREADABLE_MS = 1000;  // after an unreadable station message: no commands for this long
const G = (window.geoauv = {
  config: null, snapshot: null, shown: null, source: "none", maneuver: null, sent: 0,
  telemetryLatency: [], drawnLatency: [], keys: new Set(), padIndex: null, mode: "table6",
  axes: {}, lastTelemetry: 0, lastStation: 0, alarms: 0, banner: "", reconnects: 0,
  gone: false, profile: null, notices: [], unreadable: 0, unreadableAt: -1e9,
  view: { where: null, frames: 0, drawnLatency: [], renderer: null, antialias: null },
});
const elements = {};
const $ = (id) => elements[id] || (elements[id] = document.getElementById(id));
const keep = (list, value) => { list.push(value); if (list.length > KEEP) list.shift(); };

// ---------- connection (reconnects with back-off) ----------
const token = query.get("token");
const wsUrl = new URL("ws" + (token ? `?token=${encodeURIComponent(token)}` : ""), location.href);
wsUrl.protocol = location.protocol === "https:" ? "wss:" : "ws:";  // beside the page: its path
const nowMs = () => performance.timeOrigin + performance.now();
let ws = null, attempt = 0;
function connect() {
  ws = new WebSocket(wsUrl);
  ws.onopen = () => { attempt = 0; };
  ws.onmessage = (ev) => {
    let msg;
    try { msg = JSON.parse(ev.data); } catch (e) {  // unreadable: stop commanding, say so
      G.unreadable += 1; G.unreadableAt = performance.now();
      send({ type: "disarm", reason: "the page cannot read the station's messages" });
      return;
    }
    G.lastStation = performance.now();
    if (msg.type === "hello") { G.gone = false; G.config = msg; setup(); }
    else if (msg.type === "telemetry") {  // store it; the next animation frame draws it
      keep(G.telemetryLatency, nowMs() - msg.arrived);
      G.lastTelemetry = performance.now();
      G.snapshot = { ...G.snapshot, ...msg }; G.fresh = true;
    } else if (msg.type === "status") { G.snapshot = { ...G.snapshot, ...msg }; G.fresh = G.freshStatus = true; }
    else if (msg.type === "event") addEvent(msg);
    else if (msg.type === "notice") { G.notices.push(msg.text); flash(msg.text); }
    else if (msg.type === "bye") { G.gone = true; }
  };
  ws.onclose = () => {
    G.reconnects += 1;
    setTimeout(connect, BACKOFF_MS[Math.min(attempt++, BACKOFF_MS.length - 1)]);
  };
}
connect();
const send = (obj) => { if (ws && ws.readyState === 1) ws.send(JSON.stringify(obj)); };

// ---------- health, on a timer (not on message arrival) ----------
let audio = null;
function beep() {
  G.alarms += 1;
  try {
    audio = audio || new AudioContext();
    const o = audio.createOscillator(), g = audio.createGain();
    o.frequency.value = 880; g.gain.value = 0.2; o.connect(g); g.connect(audio.destination);
    o.start(); o.stop(audio.currentTime + 0.25);
  } catch (e) { /* no audio device: the banner alone */ }
}
function health() {
  const now = performance.now();
  let text = "";
  if (G.gone) text = "STATION GONE: the station has stopped";
  else if (now - G.unreadableAt < UNREADABLE_MS) text = "STATION UNREADABLE: a message from the station could not be read: commands stopped, disarmed";
  else if (!G.lastStation || now - G.lastStation > LOST_S * 1000) text = "STATION LOST: no messages from the station (reconnecting)";
  else if (G.config && G.config.mode !== "replay" && G.snapshot &&
           (G.snapshot.link.state === "lost" || (G.lastTelemetry && now - G.lastTelemetry > LOST_S * 1000)))
    text = "LINK LOST: no telemetry from the vehicle";
  if (text !== G.banner) {
    G.banner = text; G.bannerAt = now;
    const b = $("banner"); b.hidden = !text; b.textContent = text;
    b.className = G.gone ? "gone" : "";
    if (text) beep();
  }
}
setInterval(health, 50);

// ---------- input: W3C standard gamepad, keyboard fallback ----------
function pad() {
  const p = (navigator.getGamepads ? navigator.getGamepads() : [])[G.padIndex];
  return p && p.connected ? p : null;
}
function heldButtons() {
  const map = G.config.map, held = new Set();
  if (G.source === "pad") {
    const p = pad();
    if (!p) return null;
    for (const [name, index] of Object.entries(map.buttons)) {
      const b = p.buttons[index];
      if (b && (b.pressed || b.value > 0.5)) held.add(name);
    }
  } else if (G.source === "keyboard") {
    for (const [name, key] of Object.entries(map.keys)) if (G.keys.has(key)) held.add(name);
  } else return null;
  return held;
}
function resolve(held) {  // the same rule as ManeuverMap.resolve: all held, most buttons
  let best = null, size = 0;
  G.config.map.maneuvers.forEach((m, k) => {
    if (m.buttons.every((b) => held.has(b)) && m.buttons.length > size) { best = k; size = m.buttons.length; }
  });
  return best;
}
function deadZone(v, zone) { return Math.abs(v) <= zone ? 0 : Math.sign(v) * (Math.abs(v) - zone) / (1 - zone); }
function readAxes(p) {  // the profile: pad deflections -> wrench fractions -1..1
  const out = {};
  for (const [axis, m] of Object.entries(G.profile)) {
    let v = m.source === "triggers"
      ? (p.buttons[7]?.value || 0) - (p.buttons[6]?.value || 0)
      : (p.axes[m.index] || 0);
    v = Math.max(-1, Math.min(1, m.sign * deadZone(v, m.dead_zone)));
    out[axis] = Math.round(v * 1000) / 1000;
  }
  return out;
}
let padButtons = [];
function padEdges(p) {  // STOP and ARM on the press, not while held
  const now = p.buttons.map((b) => b.pressed || b.value > 0.5);
  if (now[STOP_BUTTON] && !padButtons[STOP_BUTTON]) stop("pad button");
  if (now[ARM_BUTTON] && !padButtons[ARM_BUTTON]) send({ type: "arm", by: "pad Start" });
  padButtons = now;
}
function tick() {
  if (!G.config || G.config.mode === "replay") return;
  if (document.visibilityState !== "visible") { notice("tab hidden: commands stopped (the vehicle's watchdog stops it)"); return; }
  if (G.source === "pad" && pad()) padEdges(pad());
  if (G.banner.startsWith("STATION")) return;  // lost, unreadable or gone: no commands (the
  // station disarms after 0.5 s without them, the vehicle's watchdog stops it)
  const held = heldButtons();
  if (held === null) {
    notice(G.config.mode === "mission" ? "" : (G.source === "none" ? "no input: connect a gamepad or press a mapped key" : "input lost: commands stopped"));
    return;
  }
  if (G.mode === "proportional" && G.source === "pad") {
    G.axes = readAxes(pad());
    send({ type: "wrench", axes: G.axes, t_page: nowMs() });
  } else {
    G.maneuver = resolve(held);
    send({ type: "command", maneuver: G.maneuver, held: [...held], t_page: nowMs() });
  }
  G.sent += 1;
  const s = G.snapshot, why = s ? s.disarm_reason : "";
  notice(s && !s.armed ? `${why.startsWith("STOP") ? "STOP sent: " : ""}disarmed (${why}): press ARM (pad Start) to drive` : "");
}
setInterval(tick, 1000 / RATE_HZ);

function stop(by) { send({ type: "stop", by }); flash(`STOP sent (${by}): disarmed until ARM`); }
window.addEventListener("gamepadconnected", (e) => {
  G.padIndex = e.gamepad.index; G.source = "pad";
  setBadge("input", `gamepad: ${e.gamepad.id.slice(0, 30)} (${e.gamepad.mapping || "non-standard"})`, "up");
});
window.addEventListener("gamepaddisconnected", (e) => {
  if (e.gamepad.index !== G.padIndex) return;
  G.padIndex = null; G.source = "none";
  send({ type: "disarm", reason: "gamepad disconnected" });
  setBadge("input", "gamepad disconnected: disarmed, commands stopped", "lost");
});
window.addEventListener("keydown", (e) => {
  if (!G.config || G.config.mode === "replay") return;
  if (e.key === " " || e.key === "Escape") { e.preventDefault(); stop("key"); return; }
  const mapped = Object.values(G.config.map.keys).includes(e.key);
  if (mapped) {
    e.preventDefault(); G.keys.add(e.key);
    if (G.source === "none") { G.source = "keyboard"; setBadge("input", "keyboard", "up"); }
  }
});
window.addEventListener("keyup", (e) => G.keys.delete(e.key));
window.addEventListener("blur", () => G.keys.clear());
$("stop").onclick = () => stop("button");
$("arm").onclick = () => send({ type: "arm", by: "button" });
$("mode").onchange = (e) => { G.mode = e.target.value; };

// ---------- drawing worker (display.js): 3-D vehicle, instruments; orbit/zoom camera ----------
const HOME = { azimuth: 2.3, elevation: 0.45, distance: 0.55 };  // from fore-starboard, above
const orbit = { ...HOME };
G.orbit = orbit;
let view = null;  // post a message to the drawing worker (display.js protocol)
function startDisplay(dims) {
  const ids = { scene: "scene", horizon: "horizon", compass: "compass", depth: "depth-bar", plot: "plot" };
  const scene = $("scene"), size = { width: scene.clientWidth, height: scene.clientHeight };
  const got = (m) => {
    Object.assign(G.view, { frames: m.frames, renderer: m.renderer, antialias: m.antialias });
    if (m.error && changed("view.error", m.error)) { G.view.error = m.error; flash(m.error); }
    for (const age of m.ages) keep(G.view.drawnLatency, age);
  };
  const canvases = {};
  if (scene.transferControlToOffscreen && window.Worker && query.get("view") !== "page") {
    for (const [k, id] of Object.entries(ids)) canvases[k] = $(id).transferControlToOffscreen();
    const worker = new Worker("/static/display-worker.js", { type: "module" });
    worker.onmessage = (e) => got(e.data);
    worker.onerror = (e) => { G.view.error = e.message; };
    view = (msg, transfer = []) => worker.postMessage(msg, transfer);
    view({ type: "init", canvases, dims, ...size }, Object.values(canvases));
    G.view.where = "worker";
  } else {  // no OffscreenCanvas (or ?view=page): the same code on this thread
    for (const [k, id] of Object.entries(ids)) canvases[k] = $(id);
    import("./display.js").then(({ handle }) => {
      view = (msg) => handle(msg, got);
      view({ type: "init", canvases, dims, ...size });
      G.view.where = "page";
      placeCamera();
    });
  }
  placeCamera(); orbitControls(scene);
}
function placeCamera() { if (view) view({ type: "camera", ...orbit }); }
function orbitControls(canvas) {
  let drag = null;
  canvas.addEventListener("pointerdown", (e) => { drag = [e.clientX, e.clientY]; canvas.setPointerCapture(e.pointerId); });
  canvas.addEventListener("pointerup", () => { drag = null; });
  canvas.addEventListener("pointermove", (e) => {
    if (!drag) return;
    orbit.azimuth -= (e.clientX - drag[0]) * 0.01;
    orbit.elevation = Math.max(-1.5, Math.min(1.5, orbit.elevation + (e.clientY - drag[1]) * 0.01));
    drag = [e.clientX, e.clientY]; placeCamera();
  });
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    orbit.distance = Math.max(0.15, Math.min(3, orbit.distance * Math.exp(e.deltaY * 0.001))); placeCamera();
  }, { passive: false });
  canvas.addEventListener("dblclick", () => { Object.assign(orbit, HOME); placeCamera(); });
}
function resize() {
  const c = $("scene");
  if (view) view({ type: "size", width: c.clientWidth, height: c.clientHeight });
}

let built = false;
function setup() {
  G.profile = G.profile || G.config.profile;
  if (G.config.mode === "replay") {
    for (const id of ["input", "arm", "stop", "mode-box", "armed"]) $(id).hidden = true;
    $("replay").hidden = false;
  }
  if (built) return;  // a reconnection: the page is already built
  built = true;
  startDisplay(G.config.vehicle.dimensions_m);
  $("help").innerHTML = "STOP: Space or Esc, pad Back/Select; ARM: pad Start.<br>" + G.config.map.maneuvers
    .map((m) => `${m.buttons.join(" + ")} (keys ${m.buttons.map((b) => G.config.map.keys[b]).join("+")}): ${m.name}`)
    .join("<br>");
  $("powers").innerHTML = G.config.vehicle.labels.map((n, k) =>
    `<div class="bar"><span class="label" title="${G.config.vehicle.thrusters[k]}">u${k + 1} ${n}</span><div class="track"><div class="fill" id="p${k}"></div><div class="centre"></div></div><span class="value" id="pv${k}">0</span></div>`).join("");
  buildMapping();
  $("play").onclick = () => send({ type: "replay", action: G.snapshot?.replay?.playing ? "pause" : "play" });
  $("timeline").onchange = (e) => send({ type: "replay", action: "seek", t: Number(e.target.value) });
  $("speed").onchange = (e) => send({ type: "replay", action: "speed", speed: Number(e.target.value) });
  window.addEventListener("resize", resize);
  requestAnimationFrame(frame);
}

// ---------- drawing: on animation frames, at most FPS a second, only what changed ----------
let lastFrame = 0, posed = "";
const afterPaint = new MessageChannel();  // a task queued in a frame runs once it is painted
afterPaint.port1.onmessage = (e) => keep(G.drawnLatency, nowMs() - e.data);
function frame(now) {
  requestAnimationFrame(frame);
  if (now - lastFrame < 1000 / FPS - 1) return;
  lastFrame = now;
  const s = G.snapshot;
  if (G.fresh) {
    G.fresh = false; show(s);
    if (G.freshStatus) { G.freshStatus = false; showStatus(s); }
    if (s.arrived !== undefined && s.arrived !== G.drawnArrived) {
      G.drawnArrived = s.arrived; afterPaint.port2.postMessage(s.arrived);
    }
    const o = s.orientation, t = s.truth;
    const key = o && [o.roll, o.pitch, o.yaw, t?.roll, t?.pitch, t?.yaw]  // a visible change:
      .map((a) => a?.toFixed(1)).join() + (o.depth ?? 0).toFixed(2);  // 0.1 degree, 1 cm
    if (view && o && key !== posed) { posed = key; view({ type: "pose", estimate: o, truth: t, arrived: s.arrived }); }
  }
}

// ---------- display ----------
const powersShown = [];
function show(s) {
  G.shown = s;  // what the page displays now (tests compare it with the vehicle's truth)
  const o = s.orientation, link = s.link;
  setBadge("link", `link: ${link.state}`, link.state);
  if (changed("link.title", link.url)) $("link").title = link.url;
  setText("quality", `${link.rate_hz} Hz · frames ${link.frames}, bad ${link.bad}, lost ${link.lost} · round trip ${link.round_trip_ms ?? "–"} ms`);
  if (G.config.mode !== "replay") {
    setBadge("armed", s.armed ? "ARMED" : `DISARMED${s.disarm_reason ? ": " + s.disarm_reason : ""}`, s.armed ? "armed" : "lost");
  }
  if (s.telemetry) {
    const t = s.telemetry, m = t.maneuver;
    const name = m === 255 ? (t.powers.some((p) => p) ? "per-motor powers" : "neutral") : G.config.map.maneuvers[m]?.name;
    setText("maneuver", `maneuver: ${name}${t.watchdog ? " (WATCHDOG: motors stopped)" : ""}`);
    t.powers.slice(0, G.config.vehicle.thrusters.length).forEach((p, k) => {
      if (powersShown[k] === p) return;
      powersShown[k] = p;
      const fill = $(`p${k}`);
      fill.style.left = `${50 + Math.min(p, 0) / 2}%`; fill.style.width = `${Math.abs(p) / 2}%`;
      setText(`pv${k}`, p > 0 ? `+${p}` : String(p));
    });
    const volts = t.battery_mv / 1000, low = t.battery_mv < G.config.low_battery_mv;
    setText("battery", `battery ${volts.toFixed(2)} V${low ? " LOW: surface and recharge" : ""}`);
    if (changed("battery.class", low)) $("battery").className = low ? "low" : "";
  }
  if (!o) return;
  const yaw = wrap180(o.yaw);
  setText("roll", o.roll.toFixed(1));
  setText("pitch", o.pitch.toFixed(1));
  setText("yaw", yaw.toFixed(1));
  setText("depth", o.depth == null ? "– (no depth sensor)" : (Math.abs(o.depth) < 0.005 ? 0 : o.depth).toFixed(2));
  setText("calib", o.calibrated
    ? `gyro bias ${o.gyro_bias.toFixed(2)} deg/s (calibrated at start); thesis 0.45x tilt: roll ${o.roll_thesis.toFixed(1)}, pitch ${o.pitch_thesis.toFixed(1)}`
    : "gyro: calibrating (hold the vehicle still)");
  if (s.truth) {
    setText("truth", `virtual vehicle truth: roll ${s.truth.roll.toFixed(1)}, pitch ${s.truth.pitch.toFixed(1)}, yaw ${wrap180(s.truth.yaw).toFixed(1)}; depth ${s.truth.z.toFixed(2)} m`);
  }
}
function showStatus(s) {  // the parts only status messages carry (10 Hz)
  if (s.mission) showMission(s.mission);
  if (s.replay) showReplay(s.replay);
}

function showMission(m) {
  $("mission").hidden = false;
  $("mission-text").innerHTML = `<b>${m.name}</b>: ${m.state}; segment <b>${m.segment}</b>; ` +
    `${m.elapsed_s.toFixed(1)} of ${m.duration_s.toFixed(1)} s, <b>${m.time_left_s.toFixed(1)} s left</b>; controller: ${m.controller}`;
  const c = $("mission-map"), g = c.getContext("2d"), plan = G.config.plan || [];
  g.clearRect(0, 0, c.width, c.height);
  const all = plan.concat(m.flown);
  if (!all.length) return;
  const half = c.width / 2;  // left: top view (east right, north up); right: side (north right, depth down)
  const span = (k) => [Math.min(...all.map((p) => p[k])), Math.max(...all.map((p) => p[k]))];
  const [n0, n1] = span(0), [e0, e1] = span(1), [d0, d1] = span(2);
  const s = Math.min((half - 20) / Math.max(e1 - e0, n1 - n0, 0.2), (c.height - 20) / Math.max(n1 - n0, d1 - d0, 0.2));
  const top = (p) => [10 + (p[1] - e0) * s, c.height - 10 - (p[0] - n0) * s];
  const side = (p) => [half + 10 + (p[0] - n0) * s, 10 + (p[2] - d0) * s];
  for (const [path, color] of [[plan, "#42a5f5"], [m.flown, "#66bb6a"]]) {
    for (const view of [top, side]) {
      g.strokeStyle = color; g.beginPath();
      path.forEach((p, i) => { const [x, y] = view(p); i ? g.lineTo(x, y) : g.moveTo(x, y); }); g.stroke();
    }
  }
  g.fillStyle = "#b8c7d6"; g.font = "11px system-ui";
  g.fillText("top view (north up)", 10, 12); g.fillText("side view (north right, depth down)", half + 10, c.height - 4);
  g.fillText("planned (blue), flown (green)", 10, c.height - 2);
}
function showReplay(r) {
  setText("play", r.playing && !r.finished ? "pause" : "play");
  const tl = $("timeline"); tl.max = r.duration;
  if (document.activeElement !== tl) tl.value = r.t;
  setText("replay-time", `${r.t.toFixed(1)} / ${r.duration.toFixed(1)} s${r.finished ? " (end)" : ""}`);
  notice("replay: read-only, no commands are sent");
}

function buildMapping() {
  const rows = G.config.axes.map((axis) => {
    const m = G.profile[axis];
    return `<tr><td>${axis}</td><td><select data-axis="${axis}" data-k="source"><option ${m.source === "axis" ? "selected" : ""}>axis</option><option ${m.source === "triggers" ? "selected" : ""}>triggers</option></select></td>` +
      `<td>index <input type="number" min="0" max="7" data-axis="${axis}" data-k="index" value="${m.index}"></td>` +
      `<td>sign <select data-axis="${axis}" data-k="sign"><option ${m.sign === 1 ? "selected" : ""}>1</option><option ${m.sign === -1 ? "selected" : ""}>-1</option></select></td>` +
      `<td>dead zone <input type="number" min="0" max="0.9" step="0.05" data-axis="${axis}" data-k="dead_zone" value="${m.dead_zone}"></td>` +
      `<td id="live-${axis}">0</td></tr>`;
  });
  $("mapping-table").innerHTML = rows.join("");
  $("mapping-table").onchange = (e) => {
    const { axis, k } = e.target.dataset;
    G.profile[axis][k] = k === "source" ? e.target.value : Number(e.target.value);
  };
  $("save-profile").onclick = () => send({ type: "profile", profile: G.profile });
  setInterval(() => { for (const a of G.config.axes) setText(`live-${a}`, (G.axes[a] ?? 0).toFixed(2)); }, 200);
}

function addEvent(e) {
  const li = document.createElement("li");
  li.textContent = `${new Date().toLocaleTimeString()} ${e.name}${e.value ? ` (${e.value})` : ""}`;
  const list = $("events"); list.prepend(li);
  while (list.children.length > 20) list.lastChild.remove();
}
const last = {};  // what each element shows now: the DOM is touched only on a change
function changed(key, value) { if (last[key] === value) return false; last[key] = value; return true; }
function setText(id, text) { if (changed(id, text)) $(id).textContent = text; }
function setBadge(id, text, state) { setText(id, text); if (changed(`${id}.class`, state)) $(id).className = `badge ${state || ""}`; }
let flashUntil = 0;
function notice(text) { if (performance.now() > flashUntil) setText("notice", text); }
function flash(text) { setText("notice", text); flashUntil = performance.now() + 3000; }
