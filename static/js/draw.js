// Drawing a live answer, the same on the Live page and the camera page: the frame, each face's box
// and label in its valence's colour, the group's emotion now (banner), and the side panel's facts.
"use strict";
const GMDraw = (() => {
  function label(ctx, text, x, y, colour, size) {
    const pad = Math.round(size * 0.3), w = ctx.measureText(text).width + 2 * pad, h = size + 2 * pad;
    const top = Math.max(0, y - h);
    ctx.fillStyle = colour; ctx.fillRect(x, top, w, h);
    ctx.fillStyle = "#fff"; ctx.fillText(text, x + pad, top + h - pad - size * 0.15);
  }

  function faces(ctx, answer, width) {
    const size = Math.max(12, Math.round(width / 45));
    ctx.lineWidth = Math.max(2, width / 300); ctx.font = `600 ${size}px system-ui, sans-serif`;
    for (const f of answer.faces || []) {
      const colour = GM.COLORS[f.valence] || GM.COLORS.neutral;
      ctx.strokeStyle = colour; ctx.strokeRect(f.x, f.y, f.w, f.h);
      label(ctx, `${f.label}${f.track != null ? " #" + f.track : ""}`, f.x, f.y, colour, size);
    }
  }

  const tone = (valence) => (valence ? GM.COLORS[valence] : "#555");  // "no face" on a dark label

  function banner(ctx, answer, width) {
    const size = Math.max(14, Math.round(width / 32)), small = Math.round(size * 0.75);
    ctx.font = `700 ${size}px system-ui, sans-serif`;
    label(ctx, `group now: ${answer.emotion || "no face"}`, 8, 8 + size * 1.6, tone(answer.emotion), size);
    ctx.font = `600 ${small}px system-ui, sans-serif`;
    label(ctx, `scene ${answer.scene}: ${answer.scene_emotion || "no face"}`, 8, 16 + size * 2.8, tone(answer.scene_emotion), small);
  }

  // the frame (an image, a bitmap or a blob of JPEG) with the answer drawn on it
  async function frame(canvas, picture, answer) {
    const bitmap = picture instanceof Blob ? await createImageBitmap(picture) : picture;
    canvas.width = bitmap.width; canvas.height = bitmap.height;
    const ctx = canvas.getContext("2d");
    ctx.drawImage(bitmap, 0, 0);
    faces(ctx, answer, bitmap.width);
    banner(ctx, answer, bitmap.width);
    canvas.dataset.faces = String((answer.faces || []).length);
    canvas.dataset.frame = String(answer.frame);
    if (bitmap.close) bitmap.close();
  }

  // the side panel: the scene so far, this frame, the numbers
  function panel(answer, $) {
    $("scene").replaceChildren(GM.el("span", { text: `Scene ${answer.scene} ` }), GM.badge(answer.scene_emotion));
    $("frame-emotion").replaceChildren(GM.badge(answer.emotion));
    $("stats").textContent = `frame ${answer.frame} · ${(answer.faces || []).length} face(s) · ${answer.latency_ms} ms · ${answer.dropped} dropped`;
    for (const e of answer.events || []) if (e.type === "scene_ended") {
      $("scenes").prepend(GM.el("li", {}, GM.el("span", { text: `Scene ${e.scene} (frames ${e.start_frame}–${e.end_frame}) ` }), GM.badge(e.emotion)));
    }
  }
  return { frame, panel };
})();
