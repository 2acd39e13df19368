// Recording timeline: valence strip, scene bands, face-size curve (Figure 2), emotion counts,
// frame inspector and scene cards, all from the REST API.
"use strict";
(() => {
  const id = document.getElementById("page").dataset.recording;
  const $ = (x) => document.getElementById(x);
  const EMOTIONS = ["angry", "disgust", "fear", "happy", "sad", "surprise", "neutral"];
  const CODE = { negative: 0, neutral: 1, positive: 2 };
  let frames = [], scenes = [], recording = null, current = 1, analyses = [];

  function showError(message) { const box = $("error"); box.hidden = false; box.textContent = message; }

  async function load() {
    try { recording = await GM.api(`/api/v1/recordings/${id}`); }
    catch (err) { showError(err.status === 404 ? `There is no recording ${id}.` : `Could not load the recording: ${err.message}`); return; }
    $("title").textContent = recording.title || `Recording ${id}`;
    if (recording.status !== "done") { showState(); return; }
    $("state").hidden = true;
    [frames, scenes, analyses] = await Promise.all([
      GM.api(`/api/v1/recordings/${id}/frames`).then((p) => p.data),
      GM.api(`/api/v1/recordings/${id}/scenes`).then((p) => p.data),
      GM.api(`/api/v1/recordings/${id}/analyses`).then((p) => p.data),
    ]);
    renderSummary(); setupCompare(); renderTimeline(null); renderScenes(); setupInspector(); setupReanalyse();
  }

  function showState() {
    const box = $("state"); box.hidden = false; box.replaceChildren();
    if (recording.status === "failed") {
      box.append(GM.el("h2", { text: "The analysis failed", style: "margin-top:0" }),
                 GM.el("p", { text: recording.error || "no reason was given" }),
                 GM.el("p", { class: "help", text: "Check that the file plays in a video player; then upload it again or re-analyse." }));
      setupReanalyse();
      return;
    }
    const pct = Math.round(100 * (recording.progress || 0));
    const label = recording.status === "live" ? "Streaming live now — open the Live page to watch." :
      recording.status === "queued" ? "Waiting for the worker…" : `Analysing… ${pct}% (${recording.frames} frames so far)`;
    const bar = GM.el("div", { class: "progress", role: "progressbar", "aria-valuenow": String(pct), "aria-valuemin": "0", "aria-valuemax": "100" });
    bar.append(GM.el("span", { style: `width:${pct}%` }));
    box.append(GM.el("p", { text: label, style: "margin-top:0" }), bar);
    setTimeout(load, 1500);
  }

  function renderSummary() {
    $("summary").hidden = false;
    $("video-emotion").replaceChildren(GM.badge(recording.emotion));
    const facts = [recording.site || "no site", GM.date(recording.created_at), `${recording.frames} frames`,
                   GM.duration(recording.duration_s), `${scenes.length} scene${scenes.length === 1 ? "" : "s"}`,
                   `method ${recording.settings.method}, β=${recording.settings.beta}, ${recording.settings.fusion} fusion, ${recording.settings.model}`];
    if (recording.decode_errors) facts.push(`${recording.decode_errors} frames could not be decoded`);
    if (recording.decode_warning) {  // a truncated or damaged file: say so, not a silent "done"
      const warn = $("decode-warning"); warn.hidden = false;
      warn.textContent = `Warning: this recording was not read whole — ${recording.decode_warning}. ` +
        "Scenes and emotions cover the decoded frames only.";
    }
    $("facts").textContent = facts.join(" · ");
    $("export-csv").href = `/api/v1/recordings/${id}/export.csv`;
    $("export-json").href = `/api/v1/recordings/${id}/export.json`;
    if (!frames.some((f) => f.faces.length)) {
      const box = $("state"); box.hidden = false;
      box.replaceChildren(GM.el("p", { style: "margin:0", text: "No face was found in this recording: there is no emotion to show. Was the camera pointed at people, and are faces at least 20 pixels tall?" }));
    }
  }

  function biggest(f) { return f.biggest_area ?? f.faces.reduce((m, x) => Math.max(m, x.w * x.h), 0); }

  function blockMaxima(beta) {
    const out = [];
    for (let s = 0; s < frames.length; s += beta) {
      let best = 0, at = null;
      for (let i = s; i < Math.min(s + beta, frames.length); i++) { const a = biggest(frames[i]); if (a > best) { best = a; at = frames[i].number; } }
      if (at !== null) out.push({ frame: at, area: best });
    }
    return out;
  }

  function describe(a) {
    const s = a.settings;
    return `${s.method}, β=${s.beta}, ${s.fusion}, ${s.model} (${GM.date(a.created_at)})`;
  }

  function setupCompare() {
    const select = $("compare"), earlier = analyses.slice(1);
    $("compare-box").hidden = earlier.length === 0;
    select.replaceChildren(GM.el("option", { value: "", text: "no comparison" }));
    for (const a of earlier) select.append(GM.el("option", { value: String(a.id), text: describe(a) }));
    select.onchange = () => renderTimeline(earlier.find((a) => String(a.id) === select.value) || null);
  }

  function renderTimeline(compare) {
    $("timeline-section").hidden = false;
    const x = frames.map((f) => f.number);
    const strip = {
      type: "heatmap", x, y: ["valence"], z: [frames.map((f) => (f.emotion ? CODE[f.emotion] : null))],
      zmin: 0, zmax: 2, showscale: false, xaxis: "x", yaxis: "y3", hoverongaps: false,
      colorscale: [[0, GM.COLORS.negative], [0.33, GM.COLORS.negative], [0.34, GM.COLORS.neutral], [0.66, GM.COLORS.neutral], [0.67, GM.COLORS.positive], [1, GM.COLORS.positive]],
      customdata: [frames.map((f) => f.emotion || "no face")], hovertemplate: "frame %{x}: %{customdata}<extra></extra>",
    };
    const bands = {
      type: "bar", orientation: "h", y: scenes.map(() => "scenes"), base: scenes.map((s) => s.start_frame - 0.5),
      x: scenes.map((s) => s.end_frame - s.start_frame + 1), xaxis: "x", yaxis: "y4",
      marker: { color: scenes.map((s) => GM.COLORS[s.emotion || "none"]), line: { color: "#fff", width: 2 } },
      text: scenes.map((s) => `Scene ${s.number}: ${s.emotion || "no face"}`), textposition: "inside", insidetextanchor: "middle",
      textfont: { color: "#fff" }, customdata: scenes.map((s) => s.number),
      hovertemplate: "%{text}<br>frames %{base:.0f}–%{x:.0f}<extra></extra>", showlegend: false,
    };
    const beta = recording.settings.beta || 10;
    const maxima = blockMaxima(beta);
    const size = { type: "scattergl", mode: "lines", x, y: frames.map(biggest), name: "biggest face (px²)", xaxis: "x", yaxis: "y2",
                   line: { color: "#444", width: 1.2 }, hovertemplate: "frame %{x}: %{y:.0f} px²<extra></extra>" };
    const blocks = { type: "scatter", mode: "markers", x: maxima.map((m) => m.frame), y: maxima.map((m) => m.area),
                     name: `block maximum (β=${beta})`, xaxis: "x", yaxis: "y2", marker: { color: "#E69F00", size: 8, symbol: "diamond", line: { color: "#000", width: 1 } } };
    const counts = EMOTIONS.map((e) => ({
      type: "scatter", mode: "lines", stackgroup: "faces", name: e, x, xaxis: "x", yaxis: "y",
      y: frames.map((f) => f.faces.filter((face) => face.label === e).length),
      line: { width: 0.5, color: GM.EMOTION_COLORS[e] }, fillcolor: GM.EMOTION_COLORS[e],
    }));
    const cuts = scenes.slice(0, -1).map((s) => ({ type: "line", xref: "x", yref: "paper", x0: s.end_frame + 0.5, x1: s.end_frame + 0.5,
                                                 y0: 0, y1: 1, line: { color: "#222", width: 1.2, dash: "dash" } }));
    const layout = {
      margin: { l: 70, r: 20, t: 10, b: 70 }, hovermode: "x unified", showlegend: true, legend: { orientation: "h", y: -0.14 },
      xaxis: { title: { text: "frame" }, range: [0.5, frames.length + 0.5], anchor: "y" },
      yaxis: { domain: [0, 0.36], title: { text: "faces by emotion" }, rangemode: "tozero" },
      yaxis2: { domain: [0.42, 0.78], title: { text: "biggest face (px²)" }, rangemode: "tozero" },
      yaxis3: { domain: [0.82, 0.9], showticklabels: true, fixedrange: true },
      yaxis4: { domain: [0.91, 1.0], showticklabels: true, fixedrange: true },
      shapes: [...cuts, { type: "line", xref: "x", yref: "paper", x0: 1, x1: 1, y0: 0, y1: 1, line: { color: "#ffbf47", width: 3 }, name: "cursor" }],
      bargap: 0,
    };
    const traces = [counts, size, blocks, strip, bands].flat();
    if (compare) {  // an earlier analysis, one above the other: squeeze the plots, add two rows on top
      Object.assign(layout.yaxis, { domain: [0, 0.28] }); Object.assign(layout.yaxis2, { domain: [0.33, 0.6] });
      Object.assign(layout.yaxis3, { domain: [0.64, 0.7] }); Object.assign(layout.yaxis4, { domain: [0.71, 0.78] });
      layout.margin.l = 110;
      layout.yaxis5 = { domain: [0.84, 0.9], fixedrange: true };
      layout.yaxis6 = { domain: [0.91, 1.0], fixedrange: true };
      layout.annotations = [{ xref: "paper", yref: "paper", x: 0, y: 0.805, xanchor: "left", showarrow: false,
                              text: `above: ${describe(compare)} · below: this analysis`, font: { size: 11 } }];
      traces.push(Object.assign({}, strip, { y: ["earlier valence"], yaxis: "y5",
        z: [compare.frame_emotions.map((e) => (e ? CODE[e] : null))], customdata: [compare.frame_emotions.map((e) => e || "no face")] }));
      traces.push(Object.assign({}, bands, { y: compare.scenes.map(() => "earlier scenes"), yaxis: "y6",
        base: compare.scenes.map((s) => s.start_frame - 0.5), x: compare.scenes.map((s) => s.end_frame - s.start_frame + 1),
        marker: { color: compare.scenes.map((s) => GM.COLORS[s.emotion || "none"]), line: { color: "#fff", width: 2 } },
        text: compare.scenes.map((s) => `Scene ${s.number}: ${s.emotion || "no face"}`), customdata: compare.scenes.map((s) => s.number) }));
    }
    Plotly.newPlot("timeline", traces, layout, { responsive: true, displaylogo: false });
    // hovermode "x unified": a click anywhere over the timeline reports the frame under the pointer
    $("timeline").removeAllListeners?.("plotly_click");
    $("timeline").on("plotly_click", (ev) => {
      const n = Math.round(ev.points[0].x);
      const scene = scenes.find((sc) => sc.start_frame <= n && n <= sc.end_frame);
      select(n);
      if (scene) highlightScene(scene.number);
    });
  }

  function setupInspector() {
    if (!frames.length) return;
    $("inspector-section").hidden = false;
    const slider = $("frame-slider"); slider.max = String(frames.length);
    slider.addEventListener("input", () => select(Number(slider.value)));
    $("prev").addEventListener("click", () => select(current - 1));
    $("next").addEventListener("click", () => select(current + 1));
    const first = frames.find((f) => f.faces.length);
    select(first ? first.number : 1);
  }

  function select(n) {
    n = Math.max(1, Math.min(frames.length, n)); current = n;
    const f = frames[n - 1];
    $("frame-slider").value = String(n);
    $("frame-number").textContent = `${n} of ${frames.length}`;
    const img = $("frame-image");
    img.src = `/api/v1/recordings/${id}/frames/${n}.jpg`;
    img.alt = `Frame ${n}: ${f.faces.length} face(s), ${f.emotion || "no face"}`;
    img.onerror = () => { img.removeAttribute("src"); img.alt = "This recording keeps no video to show frames from (live streams keep only key frames, and the server may delete uploads once analysed)."; };
    $("frame-facts").replaceChildren(GM.el("span", { text: `Frame ${n}${f.time_s != null ? ` · ${f.time_s.toFixed(2)} s` : ""} · scene ${f.scene} · ` }), GM.badge(f.emotion));
    const list = $("face-list"); list.replaceChildren();
    if (!f.faces.length) list.append(GM.el("li", { text: "No face in this frame." }));
    f.faces.forEach((face, i) => {
      const top = Object.entries(face.probs).sort((a, b) => b[1] - a[1]).slice(0, 3).map(([k, v]) => `${k} ${(100 * v).toFixed(0)}%`).join(", ");
      list.append(GM.el("li", {}, GM.badge(face.valence), GM.el("span", { text: ` face ${i + 1}${face.track != null ? ` (track ${face.track})` : ""}: ${top}` })));
    });
    const plot = $("timeline");
    if (plot && plot.layout) {
      const shapes = plot.layout.shapes.map((s) => (s.name === "cursor" ? Object.assign({}, s, { x0: n, x1: n }) : s));
      Plotly.relayout(plot, { shapes });
    }
  }

  function highlightScene(number) {
    document.querySelectorAll(".scene-card").forEach((c) => c.classList.toggle("selected", c.dataset.scene === String(number)));
  }

  function renderScenes() {
    $("scenes-section").hidden = false;
    const box = $("scenes"); box.replaceChildren();
    for (const s of scenes) {
      const total = s.end_frame - s.start_frame + 1;
      const card = GM.el("article", { class: "scene-card", tabindex: "0", "data-scene": String(s.number),
                                     "aria-label": `Scene ${s.number}, ${s.emotion || "no face"}, frames ${s.start_frame} to ${s.end_frame}` });
      card.append(s.keyframe_url ? GM.el("img", { src: s.keyframe_url, alt: `Key frame of scene ${s.number}`, loading: "lazy" })
                                 : GM.el("div", { class: "empty", text: "no key frame" }));
      const mix = GM.el("div", { class: "mix", "aria-hidden": "true" });
      for (const v of ["positive", "neutral", "negative"]) mix.append(GM.el("span", { class: v, style: `width:${100 * (s.mix[v] || 0) / total}%` }));
      const dur = s.start_s != null && s.end_s != null ? GM.duration(s.end_s - s.start_s) : `${total} frames`;
      card.append(GM.el("div", { class: "body" },
        GM.el("div", {}, GM.el("strong", { text: `Scene ${s.number} ` }), GM.badge(s.emotion)),
        GM.el("div", { class: "kv", text: `frames ${s.start_frame}–${s.end_frame} · ${dur} · ${s.people} ${s.people === 1 ? "person" : "people"}` }),
        GM.el("div", { class: "kv", text: `${s.mix.positive || 0} positive, ${s.mix.neutral || 0} neutral, ${s.mix.negative || 0} negative, ${s.mix.none || 0} without face` }),
        mix));
      const open = () => { select(s.key_frame); highlightScene(s.number); $("inspector-section").scrollIntoView({ behavior: "smooth" }); };
      card.addEventListener("click", open);
      card.addEventListener("keydown", (e) => { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); open(); } });
      box.append(card);
    }
  }

  function setupReanalyse() {
    if (recording.kind !== "upload" || setupReanalyse.done) return;
    setupReanalyse.done = true;
    $("reanalyze-section").hidden = false;
    $("re-beta").value = recording.settings.beta || 10;
    $("re-method").value = recording.settings.method || "default";
    $("reanalyze").addEventListener("submit", async (e) => {
      e.preventDefault();
      const body = { beta: Number($("re-beta").value), method: $("re-method").value };
      if ($("re-fusion").value) body.fusion = $("re-fusion").value;
      if ($("re-model").value) body.model = $("re-model").value;
      try {
        await GM.api(`/api/v1/recordings/${id}/reanalyze`, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
        for (const s of ["summary", "timeline-section", "inspector-section", "scenes-section"]) $(s).hidden = true;
        load();
      } catch (err) { showError(`Could not re-analyse: ${err.message}`); }
    });
  }

  document.addEventListener("keydown", (e) => {
    if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT" || !frames.length) return;
    if (e.key === "ArrowLeft") select(current - 1);
    if (e.key === "ArrowRight") select(current + 1);
  });
  load();
})();
