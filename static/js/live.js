// Live view: subscribes to a running stream over a websocket (no polling of frames).
"use strict";
(() => {
  const $ = (x) => document.getElementById(x);
  let socket = null, pending = null, strip = [];
  async function streams() {
    const page = await GM.api("/live/streams");
    const select = $("stream"), chosen = select.value;
    select.replaceChildren(GM.el("option", { value: "", text: page.data.length ? "choose a running stream…" : "no stream running" }));
    for (const s of page.data) select.append(GM.el("option", { value: String(s.recording_id), text: `${s.robot || "robot"} @ ${s.site || "no site"} (recording ${s.recording_id})` }));
    select.value = chosen;
    $("none").hidden = page.data.length > 0;
    if (!chosen && page.data.length === 1) { select.value = String(page.data[0].recording_id); watch(select.value); }
  }
  function drawStrip() {
    const c = $("strip"), ctx = c.getContext("2d"), n = Math.max(strip.length, 1), w = c.width / Math.max(n, 200);
    ctx.clearRect(0, 0, c.width, c.height);
    strip.slice(-Math.floor(c.width / w)).forEach((v, i) => { ctx.fillStyle = GM.COLORS[v || "none"]; ctx.fillRect(i * w, 0, Math.ceil(w), c.height); });
  }
  function drawFrame(answer, blob) {
    const img = new Image();
    img.onload = () => {
      const c = $("frame"), ctx = c.getContext("2d");
      c.width = img.width; c.height = img.height; ctx.drawImage(img, 0, 0);
      ctx.lineWidth = Math.max(2, img.width / 300); ctx.font = `${Math.max(12, img.width / 45)}px sans-serif`;
      for (const f of answer.faces) {
        ctx.strokeStyle = GM.COLORS[f.valence]; ctx.strokeRect(f.x, f.y, f.w, f.h);
        const text = `${f.label}${f.track != null ? " #" + f.track : ""}`;
        ctx.fillStyle = GM.COLORS[f.valence]; ctx.fillRect(f.x, f.y - 22, ctx.measureText(text).width + 8, 22);
        ctx.fillStyle = "#fff"; ctx.fillText(text, f.x + 4, f.y - 6);
      }
      URL.revokeObjectURL(img.src);
    };
    img.src = URL.createObjectURL(blob);
  }
  function watch(id) {
    if (socket) socket.close();
    strip = []; $("scenes").replaceChildren();
    if (!id) { $("view").hidden = true; return; }
    $("view").hidden = false;
    socket = new WebSocket(GM.wsUrl(`/api/v1/recordings/${id}/live`));
    socket.binaryType = "blob";
    socket.onmessage = (ev) => {
      if (typeof ev.data !== "string") { if (pending) drawFrame(pending, ev.data); pending = null; return; }
      const msg = JSON.parse(ev.data);
      if (msg.type === "ended") { $("stats").textContent = "The stream has ended. Its recording is on the Recordings page."; streams(); return; }
      if (msg.type !== "frame") return;
      pending = msg; strip.push(msg.emotion); drawStrip();
      $("scene").replaceChildren(GM.el("span", { text: `Scene ${msg.scene} ` }), GM.badge(msg.scene_emotion));
      $("frame-emotion").replaceChildren(GM.badge(msg.emotion));
      $("stats").textContent = `frame ${msg.frame} · ${msg.faces.length} face(s) · ${msg.latency_ms} ms · ${msg.dropped} dropped`;
      for (const e of msg.events) if (e.type === "scene_ended") {
        $("scenes").prepend(GM.el("li", {}, GM.el("span", { text: `Scene ${e.scene} (frames ${e.start_frame}–${e.end_frame}) ` }), GM.badge(e.emotion)));
      }
    };
    socket.onerror = () => { $("error").hidden = false; $("error").textContent = "The live connection failed."; };
  }
  $("stream").addEventListener("change", (e) => watch(e.target.value));
  streams().catch((err) => { $("error").hidden = false; $("error").textContent = `Could not list streams: ${err.message}`; });
  setInterval(() => streams().catch(() => {}), 5000);
})();
