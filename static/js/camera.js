// The camera page: this browser's camera streamed to /api/v1/stream as a robot would, each answer
// drawn on the frame it answers (GMDraw, as the Live page draws).
"use strict";
(() => {
  const $ = (x) => document.getElementById(x);
  const SENT_KEPT = 30;  // frames sent and not answered yet, at most (the server drops the oldest too)
  let socket = null, timer = null, stream = null, seq = 0;
  const sent = new Map();  // seq -> the JPEG sent

  function fail(message) { $("error").hidden = false; $("error").textContent = message; }

  function snapshot(canvas) {
    const v = $("video"); if (!v.videoWidth || !socket || socket.readyState !== 1) return;
    canvas.width = v.videoWidth; canvas.height = v.videoHeight; canvas.getContext("2d").drawImage(v, 0, 0);
    canvas.toBlob((jpeg) => {
      if (!jpeg || socket.readyState !== 1) return;
      sent.set(++seq, jpeg);
      if (sent.size > SENT_KEPT) sent.delete(sent.keys().next().value);
      socket.send(jpeg);
    }, "image/jpeg", 0.8);
  }

  function answer(ev) {
    const m = JSON.parse(ev.data);
    if (m.type === "error") { fail(m.message); return; }
    if (m.type !== "frame") return;
    const jpeg = sent.get(m.seq);
    for (const k of [...sent.keys()]) if (k <= m.seq) sent.delete(k);
    if (jpeg) GMDraw.frame($("frame"), jpeg, m);
    GMDraw.panel(m, $);
  }

  $("start").onclick = async () => {
    $("error").hidden = true;
    try { stream = await navigator.mediaDevices.getUserMedia({ video: { width: 640, height: 480 } }); }
    catch (err) { fail(`No camera: ${err.message}`); return; }
    $("video").srcObject = stream;
    try { await $("video").play(); } catch (err) { fail(`The camera does not play: ${err.message}`); return; }
    socket = new WebSocket(GM.wsUrl("/api/v1/stream"));
    const canvas = document.createElement("canvas"), fps = Math.max(1, Math.min(30, Number($("fps").value) || 10));
    seq = 0; sent.clear(); $("scenes").replaceChildren();
    socket.onopen = () => {
      socket.send(JSON.stringify({ site: $("site").value, robot: "browser", fps, test: $("test").checked }));
      timer = setInterval(() => snapshot(canvas), 1000 / fps);
    };
    socket.onmessage = answer;
    socket.onerror = () => fail("The connection to the server failed.");
    $("start").disabled = true; $("stop").disabled = false;
  };
  $("stop").onclick = () => {
    clearInterval(timer); if (socket && socket.readyState === 1) socket.send("end");
    if (stream) stream.getTracks().forEach((t) => t.stop());
    $("start").disabled = false; $("stop").disabled = true;
  };
})();
