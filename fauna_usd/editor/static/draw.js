// fauna-usd edit: drawing the frame and the timeline on their canvases (loaded before
// editor.js, which defines E, view, ctx, timeline, tctx and $). Coordinates are plate
// pixels (x right, y down), drawn scaled by E.scale.
"use strict";

// Every mark's colour (the legend and the browser tests read them from here).
const COLORS = {
  user: "#ff3c3c",        // user points: filled dots
  tracked: "#ff9a3c",     // tracked points: rings
  hidden: "#ff00ff",      // hidden (occluded) points: crosses
  lost: "#8c50ff",        // lost points (fauna:lost, low confidence): filled squares
  residual: "#9dff00",    // residuals: anchor to contour point, for points that pull
  anchor: "#50d0ff",      // anchors to their segment's axis
  snake: "#ffe600",       // snake lines
  selected: "#ffffff",
};
window.EDITOR_COLORS = COLORS;

const S = () => E.scale;
function toCanvas(p) { return [p[0] * S(), p[1] * S()]; }
const shown = (id) => $(id).checked;

function draw() {
  const d = E.data;
  ctx.fillStyle = "#000";
  ctx.fillRect(0, 0, view.width, view.height);
  if (shown("show-plate") && E.img) {
    ctx.drawImage(E.img, 0, 0, view.width, view.height);
    E.plateDrawn = d.frame;
  }
  const segColor = (i) => E.info.segments[i].color;
  if (shown("show-outlines")) {
    ctx.lineWidth = 1;
    for (const o of d.outlines) {
      ctx.strokeStyle = segColor(o.segment);
      poly(o.points, true);
    }
    // segment axes and handles: far ends (turn; shift: out of the plate) and the root joint (move)
    d.segments.forEach((s, i) => {
      const sel = E.info.segments[i].name === E.selectedSegment;
      ctx.strokeStyle = sel ? COLORS.selected : segColor(i);
      ctx.lineWidth = sel ? 2.5 : 1;
      poly([s.joint, s.end], false);
      dot(s.end, sel ? 5 : 3, sel ? COLORS.selected : segColor(i));
      if (sel && Math.abs(s.tilt) > 0.5) {   // the side it leans to: + toward the viewer
        const [x, y] = toCanvas(s.end);
        ctx.fillStyle = COLORS.selected; ctx.font = "11px sans-serif";
        ctx.fillText(`${s.tilt > 0 ? "+" : ""}${s.tilt.toFixed(0)}\u00b0`, x + 7, y - 5);
      }
    });
    const r = d.segments[0].joint;
    ctx.strokeStyle = COLORS.selected; ctx.lineWidth = 2;
    const [x, y] = toCanvas(r);
    ctx.strokeRect(x - 6, y - 6, 12, 12);
  }
  if (shown("show-anchors")) {
    ctx.strokeStyle = COLORS.anchor; ctx.lineWidth = 1;
    for (const a of d.anchors) a.anchors.forEach((p, k) => poly([p, a.axis[k]], false));
  }
  const snakes = shown("show-snakes") ? d.snakes : [];
  for (const s of snakes) {
    const sel = s.name === E.selectedSnake;
    ctx.strokeStyle = sel ? COLORS.selected : COLORS.snake;
    ctx.lineWidth = sel ? 2 : 1;
    poly(s.points, false);
  }
  if (shown("show-residuals")) {
    ctx.strokeStyle = COLORS.residual; ctx.lineWidth = 2;
    for (const a of d.anchors) for (const [p, q] of a.residuals) poly([p, q], false);
  }
  for (const s of snakes) {
    const sel = s.name === E.selectedSnake;
    s.points.forEach((p, k) => {
      const hot = sel && k === E.selectedPoint;
      if (!s.visible[k]) { if (shown("show-hidden")) cross(p, COLORS.hidden); }
      else if (s.lost[k]) { if (shown("show-lost")) square(p, 3.5, COLORS.lost); }
      else if (s.kind === "user") dot(p, hot ? 5 : 3.5, hot ? COLORS.selected : COLORS.user);
      else ring(p, 3.5, COLORS.tracked);
    });
  }
  if (E.drawing && E.drawing.points.length === 1) dot(E.drawing.points[0], 4, "#0f0");
  const label = `frame ${d.frame} ${d.source}` + (E.drawing ? ` - drawing ${E.drawing.name}` : "");
  ctx.fillStyle = "#fff"; ctx.font = "12px sans-serif";
  ctx.fillText(label, 6, 14);
  view.dataset.frame = d.frame;
  view.dataset.source = d.source;
}

function poly(pts, closed) {
  if (!pts.length) return;
  ctx.beginPath();
  pts.forEach((p, k) => { const [x, y] = toCanvas(p); k ? ctx.lineTo(x, y) : ctx.moveTo(x, y); });
  if (closed) ctx.closePath();
  ctx.stroke();
}
function dot(p, r, color) {
  const [x, y] = toCanvas(p);
  ctx.fillStyle = color; ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.fill();
}
function square(p, r, color) {
  const [x, y] = toCanvas(p);
  ctx.fillStyle = color; ctx.fillRect(x - r, y - r, 2 * r, 2 * r);
}
function ring(p, r, color) {
  const [x, y] = toCanvas(p);
  ctx.strokeStyle = color; ctx.lineWidth = 1.5; ctx.beginPath(); ctx.arc(x, y, r, 0, 2 * Math.PI); ctx.stroke();
}
function cross(p, color) {
  const [x, y] = toCanvas(p);
  ctx.strokeStyle = color; ctx.lineWidth = 1.5; ctx.beginPath();
  ctx.moveTo(x - 4, y - 4); ctx.lineTo(x + 4, y + 4); ctx.moveTo(x - 4, y + 4); ctx.lineTo(x + 4, y - 4);
  ctx.stroke();
}

function drawTimeline() {
  if (!E.info) return;
  const [a, b] = E.info.frames, w = timeline.width, h = timeline.height;
  const x = (f) => (b > a ? (f - a) / (b - a) : 0.5) * (w - 8) + 4;
  tctx.fillStyle = "#111"; tctx.fillRect(0, 0, w, h);
  const t = E.info.timeline;
  tctx.fillStyle = "#50c050";
  for (const f of t.solved) tctx.fillRect(x(f) - 1, h - 5, 3, 5);
  const mark = (frames, color, y0, y1) => {
    tctx.fillStyle = color;
    for (const f of frames) tctx.fillRect(x(f) - 1.5, y0, 3, y1 - y0);
  };
  mark(t.user, "#ffd000", 2, 9);
  mark(t.anchors, "#50d0ff", 10, 16);
  mark(t.keys, "#ff5050", 17, 23);
  tctx.fillStyle = "#fff";
  tctx.fillRect(x(E.frame) - 0.5, 0, 1.5, h);
}
