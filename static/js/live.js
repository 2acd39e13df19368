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
  function watch(id) {
    if (socket) socket.close();
    strip = []; $("scenes").replaceChildren();
    if (!id) { $("view").hidden = true; return; }
    $("view").hidden = false;
    socket = new WebSocket(GM.wsUrl(`/api/v1/recordings/${id}/live`));
    socket.binaryType = "blob";
    socket.onmessage = (ev) => {
      if (typeof ev.data !== "string") { if (pending) GMDraw.frame($("frame"), ev.data, pending); pending = null; return; }
      const msg = JSON.parse(ev.data);
      if (msg.type === "ended") { $("stats").textContent = "The stream has ended. Its recording is on the Recordings page."; streams(); return; }
      if (msg.type !== "frame") return;
      pending = msg; strip.push(msg.emotion); drawStrip();
      GMDraw.panel(msg, $);
    };
    socket.onerror = () => { $("error").hidden = false; $("error").textContent = "The live connection failed."; };
  }
  $("stream").addEventListener("change", (e) => watch(e.target.value));
  streams().catch((err) => { $("error").hidden = false; $("error").textContent = `Could not list streams: ${err.message}`; });
  setInterval(() => streams().catch(() => {}), 5000);
})();
