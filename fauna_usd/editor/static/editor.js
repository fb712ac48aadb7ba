// fauna-usd edit: the page. Plain JavaScript on a canvas; talks to the JSON API of
// fauna_usd/editor/server.py. Every coordinate sent or received is a plate pixel
// (x right, y down, origin at the top-left corner); the canvas shows the plate scaled.
"use strict";

const TOKEN = new URLSearchParams(location.search).get("token") || "";
const $ = (id) => document.getElementById(id);
const view = $("view"), ctx = view.getContext("2d");
const timeline = $("timeline"), tctx = timeline.getContext("2d");

const E = window.editor = {
  info: null, frame: 1, data: null, scale: 1, mode: "pose",
  selectedSegment: null, selectedSnake: null, selectedPoint: null,
  drawing: null,          // {name, points} while a new snake is drawn
  plateDrawn: null,       // the frame whose plate is on the canvas
  playing: false, busy: 0, images: new Map(), lastError: "",
};

// --- the API -------------------------------------------------------------
async function api(path, body) {
  const opts = { headers: { "X-Fauna-Token": TOKEN } };
  if (body !== undefined) {
    opts.method = "POST";
    opts.headers["Content-Type"] = "application/json";
    opts.body = JSON.stringify(body);
  }
  E.busy++;
  try {
    const r = await fetch(path, opts);
    const j = await r.json();
    if (!r.ok) throw new Error(j.error || `${r.status}`);
    return j;
  } finally { E.busy--; }
}

function status(text, error) {
  const s = $("status");
  s.textContent = text;
  s.className = error ? "error" : "";
  if (error) E.lastError = text;
}

const layer = () => $("layer").value;

async function edit(path, body, what) {
  try {
    const out = await api(path, { ...body, layer: layer() });
    status(what || `${path}: done (${out.layer || ""})`);
    await refresh();
    return out;
  } catch (e) { status(e.message, true); await refresh(); return null; }
}

// --- loading -------------------------------------------------------------
function plateImage(f) {
  if (E.images.has(f)) return E.images.get(f);
  const img = new Image();
  const p = new Promise((ok, fail) => { img.onload = () => ok(img); img.onerror = fail; });
  img.src = `/api/plate/${f}?token=${encodeURIComponent(TOKEN)}`;
  E.images.set(f, p);
  if (E.images.size > 200) E.images.delete(E.images.keys().next().value);
  return p;
}

async function loadInfo() {
  E.info = await api("/api/info");
  const [a, b] = E.info.frames;
  for (const id of ["frame", "scrub", "track-first", "track-last"]) { $(id).min = a; $(id).max = b; }
  $("scrub").max = b;
  if (!$("track-first").value) { $("track-first").value = a; $("track-last").value = b; }
  $("shot-name").textContent = E.info.name;
  const w = E.info.plate.width;
  E.scale = Math.min((window.innerWidth - 20) / w, Math.max(1, 960 / w)) || 1;
  view.width = Math.round(w * E.scale);
  view.height = Math.round(E.info.plate.height * E.scale);
  timeline.width = view.width;
  $("scrub").style.width = view.width + "px";
  fillSelect($("snake"), E.info.snakes.map((s) => s.name), E.selectedSnake);
  fillSelect($("segment"), ["", "world", ...E.info.segments.map((s) => s.name)],
    $("segment").value, { "": "(nearest)" });
  $("undo").disabled = !E.info.undo.length;
  $("redo").disabled = !E.info.redo.length;
  $("undo").title = E.info.undo.length ? "undo " + E.info.undo[E.info.undo.length - 1] : "";
  $("redo").title = E.info.redo.length ? "redo " + E.info.redo[E.info.redo.length - 1] : "";
  drawTimeline();
}

function fillSelect(sel, values, keep, labels) {
  sel.innerHTML = "";
  for (const v of values) {
    const o = document.createElement("option");
    o.value = v; o.textContent = (labels && labels[v]) || v;
    sel.appendChild(o);
  }
  if (keep !== null && values.includes(keep)) sel.value = keep;
}

async function setFrame(f) {
  const [a, b] = E.info.frames;
  f = Math.max(a, Math.min(b, Math.round(f)));
  E.frame = f;
  $("frame").value = f; $("scrub").value = f;
  const [data, img] = await Promise.all([api(`/api/frame/${f}`), plateImage(f)]);
  if (E.frame !== f) return;      // a later frame was asked for meanwhile
  E.data = data; E.img = img;
  draw();
  drawTimeline();
}

async function refresh() {
  await loadInfo();
  await setFrame(E.frame);
}

// --- hit tests (plate pixels) ---------------------------------------------
function plateXY(ev) {
  const r = view.getBoundingClientRect();
  return [(ev.clientX - r.left) / S(), (ev.clientY - r.top) / S()];
}
const dist = (p, q) => Math.hypot(p[0] - q[0], p[1] - q[1]);
function segDist(p, a, b) {
  const dx = b[0] - a[0], dy = b[1] - a[1], dd = dx * dx + dy * dy;
  const u = dd > 0 ? Math.max(0, Math.min(1, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / dd)) : 0;
  return dist(p, [a[0] + u * dx, a[1] + u * dy]);
}

function hit(p) {
  const tol = 7 / S(), d = E.data;
  if ($("show-snakes").checked) {
    for (const s of d.snakes) for (let k = 0; k < s.points.length; k++)
      if (dist(p, s.points[k]) < tol) return { kind: "point", snake: s.name, index: k };
  }
  if ($("show-outlines").checked) {
    if (dist(p, d.segments[0].joint) < tol * 1.3) return { kind: "root" };
    let best = null;
    d.segments.forEach((s, i) => {
      const de = dist(p, s.end);
      if (de < tol && (!best || de < best.d)) best = { kind: "end", segment: E.info.segments[i].name, d: de };
    });
    if (best) return best;
  }
  if ($("show-snakes").checked) {
    for (const s of d.snakes) for (let k = 1; k < s.points.length; k++)
      if (segDist(p, s.points[k - 1], s.points[k]) < tol) return { kind: "snake", snake: s.name };
  }
  if ($("show-outlines").checked) {
    let best = null;
    d.segments.forEach((s, i) => {
      const ds = segDist(p, s.joint, s.end);
      if (ds < tol && (!best || ds < best.d)) best = { kind: "segment", segment: E.info.segments[i].name, d: ds };
    });
    if (best) return best;
  }
  return null;
}

// --- interaction ------------------------------------------------------------
let drag = null;

view.addEventListener("mousedown", async (ev) => {
  if (!E.data) return;
  const p = plateXY(ev);
  if (E.mode === "snake") { await snakeClick(p); return; }
  const h = hit(p);
  if (!h) { selectSegment(null); E.selectedPoint = null; draw(); return; }
  if (h.kind === "point") {
    E.selectedSnake = h.snake; E.selectedPoint = h.index; $("snake").value = h.snake;
    drag = { ...h, start: p, moved: false };
  } else if (h.kind === "snake") {   // drag the line: move the whole snake
    E.selectedSnake = h.snake; E.selectedPoint = null; $("snake").value = h.snake;
    const s = E.data.snakes.find((s) => s.name === h.snake);
    drag = { ...h, start: p, moved: false, orig: s.points.map((q) => q.slice()) };
  } else if (h.kind === "end" || h.kind === "segment") {
    selectSegment(h.segment);
    drag = h.kind === "end" ? { ...h, moved: false, tilt: ev.shiftKey } : null;
    status(`segment ${h.segment}` + (h.kind === "end"
      ? ": drag to turn it about its joint (shift: out of the plate too; F flips its side)" : ""));
  } else if (h.kind === "root") {
    selectSegment(E.info.segments[0].name);
    drag = { kind: "root", moved: false };
  }
  draw();
});

let pending = null, inflight = false;
async function sendDrag(path, body) {   // newest wins; one request in flight
  pending = [path, body];
  if (inflight) return;
  inflight = true;
  while (pending) {
    const [p, b] = pending; pending = null;
    try { E.data = await api(p, b); draw(); } catch (e) { status(e.message, true); }
  }
  inflight = false;
}

view.addEventListener("mousemove", (ev) => {
  if (!drag) return;
  const p = plateXY(ev);
  drag.moved = true; drag.to = p;
  if (drag.kind === "point") {
    const s = E.data.snakes.find((s) => s.name === drag.snake);
    if (s) { s.points[drag.index] = p; draw(); }
  } else if (drag.kind === "snake") {
    const s = E.data.snakes.find((s) => s.name === drag.snake);
    const dx = p[0] - drag.start[0], dy = p[1] - drag.start[1];
    if (s) { s.points = drag.orig.map((q) => [q[0] + dx, q[1] + dy]); draw(); }
  } else if (drag.kind === "end") {
    const out = drag.tilt || ev.shiftKey;   // shift: the end follows the pointer, out of the plate too
    sendDrag(out ? "/api/pose/tilt" : "/api/pose/turn", { frame: E.frame, segment: drag.segment, to: p });
  } else if (drag.kind === "root") {
    sendDrag("/api/pose/move", { frame: E.frame, to: p });
  }
});

window.addEventListener("mouseup", async () => {
  const d = drag; drag = null;
  if (!d || !d.moved) return;
  if (d.kind === "point") {
    await edit("/api/snake/point", { name: d.snake, frame: E.frame, index: d.index, to: d.to },
      `moved point ${d.index} of ${d.snake}`);
  } else if (d.kind === "snake") {
    await edit("/api/snake/move", { name: d.snake, frame: E.frame,
      by: [d.to[0] - d.start[0], d.to[1] - d.start[1]] }, `moved snake ${d.snake}`);
  } else {
    while (inflight || pending) await new Promise((r) => setTimeout(r, 20));
    const s = d.segment && E.data.segments.find((x) => x.name === d.segment);
    status("pose changed (draft): Key writes it" + (s ? `; ${s.name} ${tiltText(s.tilt)}` : ""));
    await loadInfo();
  }
});

function tiltText(t) {
  return Math.abs(t) < 0.05 ? "in the plate"
    : `${Math.abs(t).toFixed(1)}\u00b0 ${t > 0 ? "toward the viewer" : "away from the viewer"}`;
}

function selectSegment(name) {
  E.selectedSegment = name;
  const s = E.info.segments.find((x) => x.name === name);
  if (s) { $("scale-length").value = s.length_scale; $("scale-width").value = s.width_scale; }
  $("scale-segment").textContent = name || "(pick a segment)";
}

async function flip() {
  if (!E.selectedSegment) { status("pick a segment first (click its axis or end)", true); return; }
  try {
    E.data = await api("/api/pose/flip", { frame: E.frame, segment: E.selectedSegment });
    draw(); loadInfo();
    const s = E.data.segments.find((x) => x.name === E.selectedSegment);
    status(`flipped ${s.name}: ${tiltText(s.tilt)} (draft): Key writes it`);
  } catch (e) { status(e.message, true); }
}

async function scaleSegment() {
  const seg = E.selectedSegment;
  if (!seg) { status("pick a segment first (click its axis or end)", true); return; }
  const out = await edit("/api/model/scale",
    { segment: seg, length: +$("scale-length").value, width: +$("scale-width").value },
    `scaled ${seg}: length ${$("scale-length").value}, width ${$("scale-width").value}`);
  if (out && out.anchor_frames.length)
    status(`scaled ${seg}; anchors at frames ${out.anchor_frames.join(", ")} were made with the old ` +
      "proportions: Anchor again there");
  if (out) selectSegment(seg);
}

function newSnakeName() {
  const names = new Set(E.info.snakes.map((s) => s.name));
  let k = 1;
  while (names.has(`snake${k}`)) k++;
  return `snake${k}`;
}

async function snakeClick(p) {
  if (!E.drawing) E.drawing = { name: newSnakeName(), points: [] };
  const dr = E.drawing;
  if (dr.points.length === 0) { dr.points.push(p); draw(); status(`${dr.name}: first point; click the next`); return; }
  if (dr.points.length === 1) {
    dr.points.push(p);
    const out = await edit("/api/snake/add",
      { name: dr.name, frame: E.frame, points: dr.points, segment: $("segment").value || null },
      `snake ${dr.name} created; click to add points, Enter to end`);
    if (!out) { E.drawing = null; return; }
    E.selectedSnake = dr.name;
    return;
  }
  dr.points.push(p);
  await edit("/api/snake/append", { name: dr.name, frame: E.frame, point: p },
    `${dr.name}: ${dr.points.length} points`);
}

function setMode(m) {
  E.mode = m;
  $("mode-pose").classList.toggle("on", m === "pose");
  $("mode-snake").classList.toggle("on", m === "snake");
  if (m !== "snake") E.drawing = null;
  if (E.data) draw();
}

async function del() {
  const name = E.selectedSnake || $("snake").value;
  if (!name) return;
  if (E.selectedPoint !== null && E.selectedSnake) {
    const out = await edit("/api/snake/delete-point", { name, frame: E.frame, index: E.selectedPoint },
      `deleted point ${E.selectedPoint} of ${name}`);
    if (out) E.selectedPoint = null;
    if (out || !confirm(`${E.lastError}\n\nRemove the whole snake ${name}?`)) return;
  }
  try {
    await api("/api/snake/remove", { name });
    status(`removed snake ${name}`);
  } catch (e) { status(e.message, true); }
  E.selectedSnake = null; E.selectedPoint = null;
  await refresh();
}

// --- track ------------------------------------------------------------------
let polling = null;
async function track(first, last) {
  try {
    const body = first === null ? {} : { first, last };
    const occl = new URLSearchParams(location.search).get("occlusion");
    if (occl) body.occlusion = occl;
    await api("/api/track", body);
    $("track-cancel").disabled = false;
    pollTrack();
  } catch (e) { status(e.message, true); }
}
async function pollTrack() {
  clearTimeout(polling);
  const st = await api("/api/track");
  E.track = st;
  const pr = $("track-progress");
  pr.max = st.total || 1; pr.value = st.done || 0;
  if (st.state === "running" || st.state === "starting") {
    status(`tracking: ${st.done}/${st.total ?? "?"} frames (${st.seconds} s)`);
    polling = setTimeout(pollTrack, 400);
    if (st.done && st.done !== E.lastDone) { E.lastDone = st.done; }
    return;
  }
  $("track-cancel").disabled = true;
  await refresh();                       // the results first, then the word that they are there
  status(`track ${st.state}` + (st.log && st.log.length ? `: ${st.log[st.log.length - 1]}` : ""),
    st.state === "failed");
}

// --- play -----------------------------------------------------------------
async function play() {
  E.playing = !E.playing;
  $("play").textContent = E.playing ? "Pause" : "Play";
  const [a, b] = E.info.frames;
  while (E.playing) {
    const t0 = performance.now();
    plateImage(E.frame < b ? E.frame + 2 : a);  // prefetch
    await setFrame(E.frame < b ? E.frame + 1 : a);
    const wait = 1000 / E.info.fps - (performance.now() - t0);
    if (wait > 0) await new Promise((r) => setTimeout(r, wait));
  }
}

// --- wiring -------------------------------------------------------------------
$("frame").addEventListener("change", () => setFrame(+$("frame").value));
$("scrub").addEventListener("input", () => setFrame(+$("scrub").value));
timeline.addEventListener("mousedown", (ev) => {
  const [a, b] = E.info.frames, r = timeline.getBoundingClientRect();
  setFrame(a + ((ev.clientX - r.left - 4) / (timeline.width - 8)) * (b - a));
});
$("play").onclick = play;
$("mode-pose").onclick = () => setMode("pose");
$("mode-snake").onclick = () => setMode("snake");
for (const id of ["show-plate", "show-outlines", "show-snakes", "show-anchors", "show-residuals",
  "show-lost", "show-hidden"]) $(id).onchange = draw;
$("flip").onclick = flip;
$("scale").onclick = scaleSegment;
$("layer").onchange = () => status(`edits go to ${layer()}`);
$("key").onclick = () => edit("/api/pose/key", { frame: E.frame }, `keyed frame ${E.frame}`);
$("key-whole").onclick = () => edit("/api/pose/key", { frame: E.frame, whole: true }, `keyed the whole pose at ${E.frame}`);
$("reset-pose").onclick = async () => { E.data = await api("/api/pose/reset", { frame: E.frame }); draw(); loadInfo(); };
$("snap").onclick = () => edit("/api/snake/snap", { frame: E.frame, names: [$("snake").value] }, `snapped ${$("snake").value}`);
$("snap-all").onclick = () => edit("/api/snake/snap", { frame: E.frame }, "snapped every snake");
$("assign").onclick = () => edit("/api/snake/segment", { name: $("snake").value, segment: $("segment").value },
  `${$("snake").value} assigned to ${$("segment").value || "the nearest segment"}`);
$("anchor").onclick = () => edit("/api/snake/anchor", { frame: E.frame, names: [$("snake").value] },
  `anchored ${$("snake").value} at frame ${E.frame}`);
$("anchor-all").onclick = () => edit("/api/snake/anchor", { frame: E.frame }, `anchored every snake at frame ${E.frame}`);
$("snake").onchange = () => { E.selectedSnake = $("snake").value; E.selectedPoint = null; draw(); };
$("delete").onclick = del;
const replay = (what) => async () => {
  try { status(`${what === "undo" ? "undid" : "redid"} ` + await api(`/api/${what}`, {})); }
  catch (e) { status(e.message, true); }
  await refresh();
  if (E.selectedSegment) selectSegment(E.selectedSegment);   // its scales may have changed
};
$("undo").onclick = replay("undo");
$("redo").onclick = replay("redo");
$("track").onclick = () => track(+$("track-first").value, +$("track-last").value);
$("track-from").onclick = () => track(E.frame, null);
$("track-changed").onclick = () => track(null, null);
$("track-cancel").onclick = async () => { try { await api("/api/track/cancel", {}); } catch (e) { status(e.message, true); } pollTrack(); };
window.addEventListener("keydown", (ev) => {
  if (ev.target.tagName === "INPUT" || ev.target.tagName === "SELECT") return;
  if ((ev.ctrlKey || ev.metaKey) && ev.key === "z") $("undo").click();
  else if ((ev.ctrlKey || ev.metaKey) && ev.key === "y") $("redo").click();
  else if (ev.key === "Enter" || ev.key === "Escape") { E.drawing = null; setMode("pose"); }
  else if (ev.key === "n") setMode("snake");
  else if (ev.key === "p") setMode("pose");
  else if (ev.key === "k") $("key").click();
  else if (ev.key === "f") flip();
  else if (ev.key === " ") { ev.preventDefault(); play(); }
  else if (ev.key === "ArrowRight") setFrame(E.frame + 1);
  else if (ev.key === "ArrowLeft") setFrame(E.frame - 1);
  else if (ev.key === "Delete" || ev.key === "Backspace") del();
});

// Plate pixel -> client (page) coordinates, for scripted tests and tools.
E.toClient = (x, y) => {
  const r = view.getBoundingClientRect();
  return [r.left + x * S(), r.top + y * S()];
};
E.setFrame = setFrame;

(async () => {
  try {
    await loadInfo();
    await setFrame(E.info.frames[0]);
    status(`${E.info.name}: frames ${E.info.frames[0]}..${E.info.frames[1]}; edits go to ${E.info.layer} (auto)`);
    const st = await api("/api/track");
    if (st.state === "running") pollTrack();
    E.ready = true;
  } catch (e) { status(e.message, true); }
})();
