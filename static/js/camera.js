// The camera page (templates/camera.html): this browser's camera streamed as a robot would.
"use strict";
(() => {
  const $ = (x) => document.getElementById(x);
  let socket = null, timer = null, stream = null;
  $("start").onclick = async () => {
    try { stream = await navigator.mediaDevices.getUserMedia({ video: { width: 640, height: 480 } }); }
    catch (err) { $("error").hidden = false; $("error").textContent = `No camera: ${err.message}`; return; }
    $("video").srcObject = stream;
    socket = new WebSocket(GM.wsUrl("/api/v1/stream"));
    const canvas = document.createElement("canvas");
    socket.onopen = () => {
      socket.send(JSON.stringify({ site: $("site").value, robot: "browser", fps: Number($("fps").value) }));
      timer = setInterval(() => {
        const v = $("video"); if (!v.videoWidth) return;
        canvas.width = v.videoWidth; canvas.height = v.videoHeight; canvas.getContext("2d").drawImage(v, 0, 0);
        canvas.toBlob((b) => b && socket.readyState === 1 && socket.send(b), "image/jpeg", 0.8);
      }, 1000 / Number($("fps").value));
    };
    socket.onmessage = (ev) => { const m = JSON.parse(ev.data); $("answer").textContent = JSON.stringify({ frame: m.frame, emotion: m.emotion, scene: m.scene, scene_emotion: m.scene_emotion, faces: (m.faces || []).map((f) => f.label), latency_ms: m.latency_ms, dropped: m.dropped }, null, 1); };
    $("start").disabled = true; $("stop").disabled = false;
  };
  $("stop").onclick = () => {
    clearInterval(timer); if (socket) { socket.send("end"); }
    if (stream) stream.getTracks().forEach((t) => t.stop());
    $("start").disabled = false; $("stop").disabled = true;
  };
})();
