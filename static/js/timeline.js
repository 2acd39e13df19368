// Recording timeline: valence strip, scene bands, face-size curve (Figure 2), emotion counts,
// frame inspector and scene cards. The page asks the server for what it draws: bins of the window
// in view (/timeline), single frames for the inspector (/frames/{n}), and frame detail only for a
// window narrow enough to step through.
"use strict";
(() => {
  const id = document.getElementById("page").dataset.recording;
  const $ = (x) => document.getElementById(x);
  const EMOTIONS = ["angry", "disgust", "fear", "happy", "sad", "surprise", "neutral"];
  const VALENCE = ["positive", "neutral", "negative", "none"];
  const CODE = { negative: 0, neutral: 1, positive: 2 };
  const DEBOUNCE_MS = 150, MIN_SPAN = 20, DETAIL_SPAN = 600, FRAME_CACHE = 2000;
  let scenes = [], people = [], recording = null, current = 1, analyses = [], total = 0;
  let view = null, target = null, bins = null, compare = null, request = 0, timer = null, plotted = false;
  const frameCache = new Map();

  function showError(message) { const box = $("error"); box.hidden = false; box.textContent = message; }

  async function load() {
    try { recording = await GM.api(`/api/v1/recordings/${id}`); }
    catch (err) { showError(err.status === 404 ? `There is no recording ${id}.` : `Could not load the recording: ${err.message}`); return; }
    $("title").textContent = recording.title || `Recording ${id}`;
    if (recording.status !== "done") { showState(); return; }
    $("state").hidden = true;
    frameCache.clear(); plotted = false; compare = null;
    let first;
    [first, scenes, analyses, people] = await Promise.all([
      GM.api(`/api/v1/recordings/${id}/timeline?bins=${binCount()}`),
      GM.api(`/api/v1/recordings/${id}/scenes`).then((p) => p.data),
      GM.api(`/api/v1/recordings/${id}/analyses?frame_emotions=false`).then((p) => p.data),
      GM.api(`/api/v1/recordings/${id}/people`).then((p) => p.data).catch(() => []),
    ]);
    bins = first; total = first.frames; view = [1, Math.max(1, total)];
    renderSummary(); setupCompare(); draw(); setupReanalyse(); setupZoom();
    // the people's lanes, the key frames and the inspector's frame once the chart is drawn: they would
    // slow plotly's start (docs/benchmarks/dashboard.md)
    GM.plotly().catch(() => {}).finally(() => {
      GMPeople.lanes($("lanes"), people, scenes, total, $("timeline")); renderScenes();
      if (total <= DETAIL_SPAN) prefetchFrames(view); setupInspector();
    });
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
    $("video-emotion").replaceChildren(GM.mood(recording.emotion, recording.shares, { low: recording.low_confidence }));
    const facts = [recording.site || "no site", GM.date(recording.created_at), `${recording.frames} frames`,
                   GM.duration(recording.duration_s), `${scenes.length} scene${scenes.length === 1 ? "" : "s"}`,
                   `method ${settingsText(recording.settings)}`];
    if (recording.decode_errors) facts.push(`${recording.decode_errors} frames could not be decoded`);
    if (recording.decode_warning) {  // a truncated or damaged file: say so, not a silent "done"
      const warn = $("decode-warning"); warn.hidden = false;
      warn.textContent = `Warning: this recording was not read whole — ${recording.decode_warning}. ` +
        "Scenes and emotions cover the decoded frames only.";
    }
    $("facts").textContent = facts.join(" · ");
    if (recording.site) {  // teach the reader this site's faces (/sites/{site}/label)
      $("facts").append(" · ", GM.el("a", { id: "label-site", href: `/sites/${encodeURIComponent(recording.site)}/label`, text: "label the site's faces" }));
    }
    $("export-csv").href = `/api/v1/recordings/${id}/export.csv`;
    $("export-json").href = `/api/v1/recordings/${id}/export.json`;
    const faces = EMOTIONS.reduce((n, e) => n + bins.faces[e].reduce((a, b) => a + b, 0), 0);
    if (!faces) {
      const box = $("state"); box.hidden = false;
      box.replaceChildren(GM.el("p", { style: "margin:0", text: "No face was found in this recording: there is no emotion to show. Was the camera pointed at people, and are faces at least 20 pixels tall?" }));
    }
  }

  function settingsText(s) {  // analyses made before smoothing was recorded have no smooth_tau_s
    const smooth = s.smooth_tau_s === undefined || s.smooth_tau_s === null ? ""
      : s.smooth_tau_s > 0 ? `, smoothing ${s.smooth_tau_s} s` : ", no smoothing";
    return `${s.method}, β=${s.beta}, ${s.fusion} fusion, ${s.model}${smooth}`;
  }

  function describe(a) {
    return `${settingsText(a.settings)} (${GM.date(a.created_at)})`;
  }

  function setupCompare() {
    const select = $("compare"), earlier = analyses.slice(1);
    $("compare-box").hidden = earlier.length === 0;
    select.replaceChildren(GM.el("option", { value: "", text: "no comparison" }));
    for (const a of earlier) select.append(GM.el("option", { value: String(a.id), text: describe(a) }));
    select.onchange = () => { compare = earlier.find((a) => String(a.id) === select.value) || null; fetchView(view, true); };
  }

  // ---- the window in view, and the bins the server sums for it ----------------------------------

  function binCount() {  // about one bin per pixel of the plot
    const width = ($("timeline").clientWidth || 1200) - 90;
    return Math.max(50, Math.min(2000, Math.round(width)));
  }

  function clampView(start, end) {
    let span = Math.max(Math.min(MIN_SPAN, total), Math.round(end - start + 1));
    span = Math.min(span, total);
    start = Math.round(start);
    start = Math.max(1, Math.min(start, total - span + 1));
    return [start, start + span - 1];
  }

  function schedule(start, end) {
    const next = clampView(start, end);
    target = next;  // zoom and pan steps compose before the answer comes
    clearTimeout(timer);
    timer = setTimeout(() => fetchView(next), DEBOUNCE_MS);
  }

  async function fetchView(next, force = false) {
    if (!force && bins && next[0] === bins.start && next[1] === bins.end) { view = next; target = null; return; }
    const mine = ++request;
    let url = `/api/v1/recordings/${id}/timeline?start=${next[0]}&end=${next[1]}&bins=${binCount()}`;
    if (compare) url += `&compare=${compare.id}`;
    let got;
    try { got = await GM.api(url); } catch (err) { showError(`Could not load the timeline: ${err.message}`); return; }
    if (mine !== request) return;  // a newer view was asked for meanwhile
    bins = got; view = next; target = null;
    draw();
    if (next[1] - next[0] + 1 <= DETAIL_SPAN) prefetchFrames(next);
  }

  async function prefetchFrames([start, end]) {  // frame detail only for a window narrow enough to step through
    if (!(frameCache.has(start) && frameCache.has(end))) {
      try {
        const page = await GM.api(`/api/v1/recordings/${id}/frames?start=${start}&end=${end}`);
        for (const f of page.data) remember(f);
      } catch (err) { return; /* the inspector asks frame by frame then */ }
    }
    if (people.length && view && view[0] === start && view[1] === end) {  // each person's frames in their lane
      const shown = [];
      for (let n = start; n <= end; n++) if (frameCache.has(n)) shown.push(frameCache.get(n));
      GMPeople.detail($("lanes"), shown, start, end);
    }
  }

  function remember(f) {
    frameCache.set(f.number, f);
    if (frameCache.size > FRAME_CACHE) frameCache.delete(frameCache.keys().next().value);
  }

  function dominant(counts, i) {
    let best = 3, most = -1;
    VALENCE.forEach((v, k) => { if (counts[v][i] > most) { most = counts[v][i]; best = k; } });
    return VALENCE[best] === "none" ? null : VALENCE[best];
  }

  function centres(b) { return b.bin_start.map((s, i) => (s + b.bin_end[i]) / 2); }

  function draw() {
    if (!window.Plotly) {  // the facts and scenes are on the page already; the chart follows
      GM.plotly().then(draw, (err) => showError(err.message)); return;
    }
    $("timeline-section").hidden = false;
    const b = bins, x = centres(b), n = b.bins, one = b.bin_frames === 1;
    const emotion = x.map((_, i) => dominant(b.emotions, i));
    const hover = x.map((_, i) => one ? (emotion[i] || "no face")
      : `${emotion[i] || "no face"} (${b.emotions.positive[i]} positive, ${b.emotions.neutral[i]} neutral, ${b.emotions.negative[i]} negative, ${b.emotions.none[i]} without face)`);
    const frameLabel = x.map((_, i) => one ? `frame ${b.bin_start[i]}` : `frames ${b.bin_start[i]}–${b.bin_end[i]}`);
    const strip = {
      type: "heatmap", x, y: ["valence"], z: [emotion.map((e) => (e ? CODE[e] : null))],
      zmin: 0, zmax: 2, showscale: false, xaxis: "x", yaxis: "y3", hoverongaps: false,
      colorscale: [[0, GM.COLORS.negative], [0.33, GM.COLORS.negative], [0.34, GM.COLORS.neutral], [0.66, GM.COLORS.neutral], [0.67, GM.COLORS.positive], [1, GM.COLORS.positive]],
      customdata: [hover], text: [frameLabel], hovertemplate: "%{text}: %{customdata}<extra></extra>",
    };
    const bandScenes = b.scenes;
    const told = new Map(scenes.map((s) => [s.number, s]));  // a scene told whole: mixed or not, how sure
    const bandText = (s) => {
      const whole = told.get(s.number) || {};
      const mixed = whole.shares && whole.shares.mixed;
      return `Scene ${s.number}: ${mixed ? `mixed (${s.emotion} leads)` : s.emotion || "no face"}${whole.low_confidence ? " · low confidence" : ""}`;
    };
    const bands = {
      type: "bar", orientation: "h", y: bandScenes.map(() => "scenes"), base: bandScenes.map((s) => s.start_frame - 0.5),
      x: bandScenes.map((s) => s.end_frame - s.start_frame + 1), xaxis: "x", yaxis: "y4",
      marker: { color: bandScenes.map((s) => GM.COLORS[s.emotion || "none"]), line: { color: "#fff", width: 2 },
                pattern: { shape: bandScenes.map((s) => ((told.get(s.number) || {}).shares || {}).mixed ? "/" : ""), fgcolor: "rgba(255,255,255,0.55)", size: 10, solidity: 0.12 } },
      text: bandScenes.map(bandText), textposition: "inside", insidetextanchor: "middle",
      textfont: { color: "#fff" }, customdata: bandScenes.map((s) => s.number),
      hovertemplate: "%{text}<extra></extra>", showlegend: false,
    };
    const beta = b.beta;
    // SVG, not WebGL: plotly's WebGL traces compile code at run time, which the CSP (no 'unsafe-eval')
    // refuses; the server sends at most a point per pixel anyway
    const size = { type: "scatter", mode: "lines", x: b.biggest_frame.map((f, i) => f ?? x[i]), y: b.biggest_area,
                   name: one ? "biggest face (px²)" : `biggest face per ${b.bin_frames} frames (px²)`, xaxis: "x", yaxis: "y2",
                   line: { color: "#444", width: 1.2 }, hovertemplate: "frame %{x}: %{y:.0f} px²<extra></extra>" };
    const maxima = b.blocks || { frame: [], area: [] };
    const blocks = { type: "scatter", mode: "markers", x: maxima.frame, y: maxima.area,
                     name: b.blocks ? `block maximum (β=${beta})` : `block maxima (β=${beta}): zoom in to see them`, xaxis: "x", yaxis: "y2",
                     marker: { color: "#E69F00", size: 8, symbol: "diamond", line: { color: "#000", width: 1 } } };
    const counts = EMOTIONS.map((e) => ({
      type: "scatter", mode: "lines", stackgroup: "faces", name: e, x, xaxis: "x", yaxis: "y",
      y: b.faces[e].map((c, i) => (b.frame_count[i] ? c / b.frame_count[i] : 0)),
      line: { width: 0.5, color: GM.EMOTION_COLORS[e] }, fillcolor: GM.EMOTION_COLORS[e],
      hovertemplate: one ? `${e}: %{y}<extra></extra>` : `${e}: %{y:.2f} a frame<extra></extra>`,
    }));
    const last = scenes.length ? scenes[scenes.length - 1].number : 0;
    const cuts = bandScenes.filter((s) => s.number !== last).map((s) => ({ type: "line", xref: "x", yref: "paper",
      x0: s.end_frame + 0.5, x1: s.end_frame + 0.5, y0: 0, y1: 1, line: { color: "#222", width: 1.2, dash: "dash" } }));
    const layout = {
      margin: { l: 70, r: 20, t: 10, b: 70 }, hovermode: "x unified", showlegend: true, legend: { orientation: "h", y: -0.14 },
      dragmode: "pan",
      xaxis: { title: { text: "frame" }, range: [view[0] - 0.5, view[1] + 0.5], anchor: "y" },
      yaxis: { domain: [0, 0.36], title: { text: one ? "faces by emotion" : "faces by emotion (a frame)" }, rangemode: "tozero", fixedrange: true },
      yaxis2: { domain: [0.42, 0.78], title: { text: "biggest face (px²)" }, rangemode: "tozero", fixedrange: true },
      yaxis3: { domain: [0.82, 0.9], showticklabels: true, fixedrange: true },
      yaxis4: { domain: [0.91, 1.0], showticklabels: true, fixedrange: true },
      shapes: [...cuts, cursorShape(current)],
      bargap: 0,
    };
    const traces = [counts, size, blocks, strip, bands].flat();
    if (compare && b.compare) {  // an earlier analysis, one above the other: squeeze the plots, add two rows on top
      Object.assign(layout.yaxis, { domain: [0, 0.28] }); Object.assign(layout.yaxis2, { domain: [0.33, 0.6] });
      Object.assign(layout.yaxis3, { domain: [0.64, 0.7] }); Object.assign(layout.yaxis4, { domain: [0.71, 0.78] });
      layout.margin.l = 110;
      layout.yaxis5 = { domain: [0.84, 0.9], fixedrange: true };
      layout.yaxis6 = { domain: [0.91, 1.0], fixedrange: true };
      layout.annotations = [{ xref: "paper", yref: "paper", x: 0, y: 0.805, xanchor: "left", showarrow: false,
                              text: `above: ${describe(compare)} · below: this analysis`, font: { size: 11 } }];
      const earlier = x.map((_, i) => dominant(b.compare.emotions, i));
      const cs = b.compare.scenes;
      traces.push(Object.assign({}, strip, { y: ["earlier valence"], yaxis: "y5",
        z: [earlier.map((e) => (e ? CODE[e] : null))], customdata: [earlier.map((e) => e || "no face")] }));
      traces.push(Object.assign({}, bands, { y: cs.map(() => "earlier scenes"), yaxis: "y6",
        base: cs.map((s) => s.start_frame - 0.5), x: cs.map((s) => s.end_frame - s.start_frame + 1),
        marker: { color: cs.map((s) => GM.COLORS[s.emotion || "none"]), line: { color: "#fff", width: 2 } },
        text: cs.map((s) => `Scene ${s.number}: ${s.emotion || "no face"}`), customdata: cs.map((s) => s.number) }));
    }
    const plot = $("timeline");
    plot.dataset.binFrames = String(b.bin_frames);
    plot.dataset.view = `${view[0]}-${view[1]}`;
    Plotly.react(plot, traces, layout, { responsive: true, displaylogo: false, scrollZoom: true,
                                         modeBarButtonsToRemove: ["autoScale2d", "lasso2d", "select2d"] });
    $("view").textContent = `frames ${view[0]}–${view[1]} of ${total}` + (n ? ` · ${b.bin_frames === 1 ? "one frame" : `${b.bin_frames} frames`} a column` : "");
    if (!plotted) {
      plotted = true;
      // hovermode "x unified": a click anywhere over the timeline reports the frame under the pointer
      plot.on("plotly_click", (ev) => {
        const k = Math.max(1, Math.min(total, Math.round(ev.points[0].x)));
        const scene = scenes.find((sc) => sc.start_frame <= k && k <= sc.end_frame);
        select(k);
        if (scene) highlightScene(scene.number);
      });
      plot.on("plotly_relayout", (ev) => {  // wheel, drag, brush, double click
        if (ev["xaxis.autorange"]) { schedule(1, total); return; }
        const lo = ev["xaxis.range[0]"] ?? (ev["xaxis.range"] || [])[0];
        const hi = ev["xaxis.range[1]"] ?? (ev["xaxis.range"] || [])[1];
        if (lo === undefined || hi === undefined) return;  // e.g. the cursor moved
        schedule(lo + 0.5, hi - 0.5);
      });
    }
  }

  function cursorShape(n) {
    return { type: "line", xref: "x", yref: "paper", x0: n, x1: n, y0: 0, y1: 1, line: { color: "#ffbf47", width: 3 }, name: "cursor" };
  }

  function zoom(factor, around) {
    const [lo, hi] = target || view;
    const span = hi - lo + 1, mid = around ?? (lo + hi) / 2, next = Math.round(span * factor);
    const start = Math.round(mid - (next - 1) / 2);
    schedule(start, start + next - 1);
  }

  function pan(fraction) {
    const [lo, hi] = target || view;
    const span = hi - lo + 1, shift = Math.round(span * fraction) || Math.sign(fraction);
    schedule(lo + shift, hi + shift);
  }

  function setupZoom() {
    if (setupZoom.done) return;
    setupZoom.done = true;
    $("zoom-in").addEventListener("click", () => zoom(0.5));
    $("zoom-out").addEventListener("click", () => zoom(2));
    $("zoom-all").addEventListener("click", () => schedule(1, total));
    $("pan-left").addEventListener("click", () => pan(-0.5));
    $("pan-right").addEventListener("click", () => pan(0.5));
  }

  // ---- the frame inspector ---------------------------------------------------------------------

  function setupInspector() {
    if (!total) return;
    $("inspector-section").hidden = false;
    const slider = $("frame-slider"); slider.max = String(total);
    if (!setupInspector.done) {
      setupInspector.done = true;
      slider.addEventListener("input", () => select(Number(slider.value)));
      $("prev").addEventListener("click", () => select(current - 1));
      $("next").addEventListener("click", () => select(current + 1));
    }
    const first = bins.biggest_frame.find((f) => f);
    select(first || 1);
  }

  async function frame(n) {
    if (frameCache.has(n)) return frameCache.get(n);
    const f = await GM.api(`/api/v1/recordings/${id}/frames/${n}`);
    remember(f);
    return f;
  }

  async function select(n) {
    n = Math.max(1, Math.min(total, n)); current = n;
    $("frame-slider").value = String(n);
    $("frame-number").textContent = `${n} of ${total}`;
    const plot = $("timeline");
    if (plot && plot.layout) {
      const shapes = plot.layout.shapes.map((s) => (s.name === "cursor" ? cursorShape(n) : s));
      Plotly.relayout(plot, { shapes });
      if (n < view[0] || n > view[1]) { const half = (view[1] - view[0]) / 2; schedule(n - half, n + half); }
    }
    let f;
    try { f = await frame(n); } catch (err) { showError(`Could not load frame ${n}: ${err.message}`); return; }
    if (n !== current) return;  // stepped on meanwhile
    const img = $("frame-image");
    img.src = `/api/v1/recordings/${id}/frames/${n}.jpg?v=${recording.version}`;  // one URL per analysis: caching is safe
    img.alt = `Frame ${n}: ${f.faces.length} face(s), ${f.emotion || "no face"}`;
    img.onerror = () => { img.removeAttribute("src"); img.alt = "This recording keeps no video to show frames from (live streams keep only key frames, and the server may delete uploads once analysed)."; };
    $("frame-facts").replaceChildren(GM.el("span", { text: `Frame ${n}${f.time_s != null ? ` · ${f.time_s.toFixed(2)} s` : ""} · scene ${f.scene} · ` }), GM.badge(f.emotion));
    const list = $("face-list"); list.replaceChildren();
    if (!f.faces.length) list.append(GM.el("li", { text: "No face in this frame." }));
    f.faces.forEach((face, i) => {
      const top = Object.entries(face.probs).sort((a, b) => b[1] - a[1]).slice(0, 3).map(([k, v]) => `${k} ${(100 * v).toFixed(0)}%`).join(", ");
      list.append(GM.el("li", {}, GM.badge(face.valence), GM.el("span", { text: ` face ${i + 1}${face.track != null ? ` (track ${face.track})` : ""}: ${top}` })));
    });
    // the shown frame, for the labels section (labels.js)
    const scene = scenes.find((sc) => sc.start_frame <= n && n <= sc.end_frame) || null;
    document.dispatchEvent(new CustomEvent("gm:frame", { detail: { recording, number: n, total, frame: f, scene } }));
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
      const dur = s.start_s != null && s.end_s != null ? GM.duration(s.end_s - s.start_s) : `${total} frames`;
      card.append(GM.el("div", { class: "body" },
        GM.el("div", { class: "scene-title" }, GM.el("strong", { text: `Scene ${s.number}` }), GM.mood(s.emotion, s.shares, { low: s.low_confidence })),
        GM.el("div", { class: "kv", text: `frames ${s.start_frame}–${s.end_frame} · ${dur} · ${s.people} ${s.people === 1 ? "person" : "people"}` }),
        GM.el("div", { class: "kv", text: `${s.mix.positive || 0} positive, ${s.mix.neutral || 0} neutral, ${s.mix.negative || 0} negative, ${s.mix.none || 0} without face` }),
        GMPeople.ofScene(people, s.number)));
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
      if ($("re-smooth").value !== "") body.smooth_tau_s = Number($("re-smooth").value);
      try {
        await GM.api(`/api/v1/recordings/${id}/reanalyze`, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
        for (const s of ["summary", "timeline-section", "inspector-section", "scenes-section"]) $(s).hidden = true;
        load();
      } catch (err) { showError(`Could not re-analyse: ${err.message}`); }
    });
  }

  document.addEventListener("keydown", (e) => {
    if (e.target.tagName === "INPUT" || e.target.tagName === "SELECT" || !total) return;
    if (e.shiftKey && e.key === "ArrowLeft") { e.preventDefault(); pan(-0.25); return; }
    if (e.shiftKey && e.key === "ArrowRight") { e.preventDefault(); pan(0.25); return; }
    if (e.key === "ArrowLeft") select(current - 1);
    if (e.key === "ArrowRight") select(current + 1);
    if (e.key === "+" || e.key === "=") zoom(0.5, current >= view[0] && current <= view[1] ? current : undefined);
    if (e.key === "-" || e.key === "_") zoom(2);
    if (e.key === "0") schedule(1, total);
  });
  load();
})();
