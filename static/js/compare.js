// Compare page: two analyses (of two recordings, or two of one) side by side. The page names them
// by id only (?a=REC[:ANALYSIS]&b=...); the server bins both on one axis (/api/v1/compare).
"use strict";
(() => {
  const $ = (x) => document.getElementById(x);
  const params = new URLSearchParams(location.search);
  const KEYS = ["positive", "neutral", "negative"];
  const CODE = { none: 0, negative: 1, neutral: 2, positive: 3 };  // a bin past a recording's end stays empty
  const SIDES = ["a", "b"];

  function showError(message) { const box = $("error"); box.hidden = false; box.textContent = message; }
  const pct = (x) => (x == null ? "–" : `${(100 * x).toFixed(1)}%`);

  function settingsLine(s) {
    return [s.method, s.beta != null ? `β=${s.beta}` : null, s.fusion, s.model,
            s.smooth_tau_s != null ? (s.smooth_tau_s > 0 ? `smoothing ${s.smooth_tau_s} s` : "no smoothing") : null]
      .filter(Boolean).join(", ");
  }

  function parse(text) {
    const m = /^(\d+)(?::(\d+))?$/.exec(text || "");
    return m ? { recording: m[1], analysis: m[2] || "" } : null;
  }

  // ---- the pickers ------------------------------------------------------------------------------

  async function fillAnalyses(side, wanted) {
    const select = $(`ana-${side}`), rid = $(`rec-${side}`).value;
    select.replaceChildren(GM.el("option", { value: "", text: "its latest" }));
    if (!rid) return;
    let rows = [];
    try { rows = (await GM.api(`/api/v1/recordings/${rid}/analyses?frame_emotions=false`)).data; }
    catch (err) { showError(`Could not list the analyses of recording ${rid}: ${err.message}`); return; }
    for (const a of rows) {
      select.append(GM.el("option", { value: String(a.id), text: `analysis ${a.id}: ${settingsLine(a.settings)} (${GM.date(a.created_at)})` }));
    }
    select.value = wanted && rows.some((a) => String(a.id) === wanted) ? wanted : "";
  }

  async function setupPickers(picks) {
    let recordings = [];
    try { recordings = (await GM.api("/api/v1/recordings?status=done&limit=500")).data; }
    catch (err) { showError(`Could not list the recordings: ${err.message}`); }
    for (const side of SIDES) {
      const select = $(`rec-${side}`);
      select.replaceChildren(GM.el("option", { value: "", text: "choose a recording" }));
      for (const r of recordings) select.append(GM.el("option", { value: String(r.id), text: `${r.id}: ${r.title}${r.site ? ` · ${r.site}` : ""}` }));
      const pick = picks[side];
      if (pick && !recordings.some((r) => String(r.id) === pick.recording)) {  // e.g. older than the list
        select.append(GM.el("option", { value: pick.recording, text: `recording ${pick.recording}` }));
      }
      select.value = pick ? pick.recording : "";
      select.addEventListener("change", () => fillAnalyses(side, ""));
      await fillAnalyses(side, pick ? pick.analysis : "");
    }
    $("pick").addEventListener("submit", (e) => {
      e.preventDefault();
      const q = new URLSearchParams();
      for (const side of SIDES) {
        const rid = $(`rec-${side}`).value, aid = $(`ana-${side}`).value;
        if (!rid) { showError(`Choose a recording for ${side.toUpperCase()}.`); return; }
        q.set(side, aid ? `${rid}:${aid}` : rid);
      }
      location.assign(`/compare?${q}`);
    });
  }

  // ---- the comparison ---------------------------------------------------------------------------

  function sideName(i) { return SIDES[i].toUpperCase(); }

  const noFace = (sh) => sh.frames - sh.with_face;

  function summary(side, i) {
    const r = side.recording, a = side.analysis, sh = side.shares;
    const card = GM.el("article", { class: "card", "data-side": SIDES[i] });
    card.append(GM.el("h3", {}, GM.el("span", { class: "side-tag", text: sideName(i) }),
      GM.el("a", { href: `/recordings/${r.id}`, text: r.title || `Recording ${r.id}` })));
    card.append(GM.el("div", { class: "kv", text: `recording ${r.id}${r.site ? ` · ${r.site}` : ""} · ${GM.date(r.created_at)} · ${sh.frames} frames` +
      (r.fps ? ` · ${GM.duration(sh.frames / r.fps)}` : "") }));
    card.append(GM.el("div", { class: "kv", text: `analysis ${a.id}${a.current ? " (the one shown)" : ""}: ${settingsLine(a.settings)}` }));
    card.append(GM.el("div", { class: "kv" }, GM.el("span", { text: "Group emotion of the whole recording: " }), GM.badge(a.emotion),
      GM.el("span", { text: sh.mixed ? " · mixed (no valence holds half the frames, or two are within 10 points)" : "" })));
    const mix = GM.el("div", { class: "mix", "aria-hidden": "true" });
    for (const k of KEYS) {
      const part = GM.el("span", { class: k }); part.style.width = `${sh.frames ? (100 * sh.counts[k]) / sh.frames : 0}%`; mix.append(part);
    }
    card.append(mix);
    const iv = sh.interval;
    const table = GM.el("table", { class: "shares" });
    const heads = ["valence", "frames", "% of frames with a face"];
    if (iv) heads.push(`${Math.round(100 * iv.level)}% interval (${iv.n} ${iv.n === 1 ? "person" : "people"})`);
    table.append(GM.el("thead", {}, GM.el("tr", {}, ...heads.map((t) => GM.el("th", { scope: "col", text: t })))));
    const body = GM.el("tbody");
    for (const k of KEYS) {
      const row = GM.el("tr", { "data-valence": k }, GM.el("td", {}, GM.badge(k)), GM.el("td", { class: "num", text: String(sh.counts[k]) }),
                        GM.el("td", { class: "num share", text: sh.with_face ? `${sh.percent[k].toFixed(1)}%` : "–" }));
      if (iv) row.append(GM.el("td", { class: "num", text: `${iv[k][0].toFixed(0)}–${iv[k][1].toFixed(0)}%` }));
      body.append(row);
    }
    const none = GM.el("tr", { "data-valence": "none" }, GM.el("td", {}, GM.badge(null)), GM.el("td", { class: "num", text: String(noFace(sh)) }),
                       GM.el("td", { class: "num", text: sh.frames ? `${(100 * noFace(sh) / sh.frames).toFixed(1)}% of all frames` : "–" }));
    if (iv) none.append(GM.el("td"));
    body.append(none);
    table.append(body);
    card.append(table);
    if (sh.faces) {
      const top = Object.entries(sh.label_percent).filter(([, v]) => v > 0).sort((x, y) => y[1] - x[1]);
      card.append(GM.el("div", { class: "kv label-shares", text: `Faces read (${sh.faces}): ` + top.map(([k, v]) => `${k} ${v.toFixed(1)}%`).join(", ") }));
    } else if (!a.current) {
      card.append(GM.el("div", { class: "kv", text: "An earlier analysis keeps its frames' valences only: no face labels or people." }));
    }
    return card;
  }

  // how the side's analysis agrees with the recording's staff labels (/api/v1/recordings/{id}/agreement)
  async function agreementOf(side, card) {
    const r = side.recording, a = side.analysis;
    const box = GM.el("div", { class: "compare-agreement", "data-analysis": String(a.id) });
    box.append(GM.el("h4", { text: "Agreement with staff labels" }));
    card.append(box);
    let got;
    try { got = await GM.api(`/api/v1/recordings/${r.id}/agreement`); }
    catch (err) { box.append(GM.el("div", { class: "kv", text: `Could not score it: ${err.message}` })); return; }
    const mine = got.data.find((x) => x.id === a.id);
    if (!got.labels) {
      box.append(GM.el("div", { class: "kv none", text: "No staff labels on this recording yet. " },
        GM.el("a", { href: `/recordings/${r.id}`, text: "Label its frames" }),
        GM.el("span", { text: r.site ? " or " : "." }),
        ...(r.site ? [GM.el("a", { href: `/sites/${encodeURIComponent(r.site)}/label`, text: "its site's faces" }), GM.el("span", { text: "." })] : [])));
      return;
    }
    const frames = GM.el("div", { class: "kv frames" });
    if (mine && mine.frames_labelled) {
      frames.append(GM.el("strong", { class: "frame-accuracy", text: pct(mine.accuracy) }),
        GM.el("span", { text: ` of ${mine.frames_labelled} labelled frames agree (${mine.frames_correct})` }));
    } else frames.textContent = "Frames: no frame or scene is labelled.";
    box.append(frames);
    const faces = GM.el("div", { class: "kv faces" });
    if (got.faces && got.faces.labelled) {
      const f = got.faces;
      if (a.current) {
        faces.append(GM.el("strong", { class: "face-accuracy", text: pct(f.valence_accuracy) }),
          GM.el("span", { text: ` of ${f.matched} labelled faces found read with their valence` +
            (f.emotions_labelled ? `, ${pct(f.emotion_accuracy)} of ${f.emotions_labelled} with their emotion` : "") +
            (f.matched < f.labelled ? ` (${f.labelled - f.matched} of ${f.labelled} face labels match no face it found)` : "") }));
      } else {
        faces.textContent = `Faces: ${f.labelled} face labels, scored only against the analysis shown now (an earlier analysis keeps its frames' valences, not its faces).`;
      }
    } else faces.textContent = "Faces: no face is labelled.";
    box.append(faces);
  }

  function sceneTable(side, i, axis) {
    const card = GM.el("article", { class: "card", "data-side": SIDES[i] });
    card.append(GM.el("h3", {}, GM.el("span", { class: "side-tag", text: sideName(i) }), GM.el("span", { text: `${side.scenes.length} scene${side.scenes.length === 1 ? "" : "s"}` })));
    const table = GM.el("table", { class: "scenes-compare" });
    table.append(GM.el("thead", {}, GM.el("tr", {}, ...["scene", axis === "s" ? "time" : "frames", "emotion", "positive", "neutral", "negative", "no face"].map((t) => GM.el("th", { scope: "col", text: t })))));
    const body = GM.el("tbody");
    for (const s of side.scenes) {
      const when = axis === "s" ? `${s.start_s.toFixed(1)}–${s.end_s.toFixed(1)} s` : `${s.start_frame}–${s.end_frame}`;
      body.append(GM.el("tr", { "data-scene": String(s.number) }, GM.el("td", { text: String(s.number) }), GM.el("td", { text: when }),
        GM.el("td", {}, GM.badge(s.emotion), GM.el("span", { class: "kv", text: s.shares.mixed ? " mixed" : "" })),
        ...KEYS.map((k) => GM.el("td", { class: "num", text: s.shares.with_face ? `${s.shares.counts[k]} (${s.shares.percent[k].toFixed(0)}%)` : "0" })),
        GM.el("td", { class: "num", text: String(noFace(s.shares)) })));
    }
    table.append(body);
    card.append(table);
    return card;
  }

  function dominant(counts, j) {
    let best = null, most = 0;
    for (const k of KEYS) if (counts[k][j] > most) { most = counts[k][j]; best = k; }
    return counts.none[j] > most ? null : best;
  }

  function drawStrips(got) {
    const w = got.bin_width, unit = got.axis === "s" ? "s" : "frame";
    const x = Array.from({ length: got.bins }, (_, j) => (j + 0.5) * w);
    const colorscale = [[0, GM.COLORS.none], [0.24, GM.COLORS.none], [0.25, GM.COLORS.negative], [0.49, GM.COLORS.negative],
                        [0.5, GM.COLORS.neutral], [0.74, GM.COLORS.neutral], [0.75, GM.COLORS.positive], [1, GM.COLORS.positive]];
    const traces = [];
    const rows = [];  // top to bottom: A's scenes, A's valence, B's valence, B's scenes
    got.sides.forEach((side, i) => {
      const name = sideName(i), emo = x.map((_, j) => dominant(side.counts, j));
      const inside = x.map((xj) => xj <= side.length);
      const hover = x.map((_, j) => `${name}: ${(j * w).toFixed(unit === "s" ? 1 : 0)}–${((j + 1) * w).toFixed(unit === "s" ? 1 : 0)} ${unit}: ` +
        `${side.counts.positive[j]} positive, ${side.counts.neutral[j]} neutral, ${side.counts.negative[j]} negative, ${side.counts.none[j]} without face`);
      const strip = { type: "heatmap", x, y: [`${name} valence`], z: [emo.map((e, j) => (inside[j] ? CODE[e || "none"] : null))], zmin: 0, zmax: 3,
                      showscale: false, hoverongaps: false, colorscale, customdata: [hover], hovertemplate: "%{customdata}<extra></extra>" };
      const per = got.axis === "s" ? side.recording.fps : 1;
      const sc = side.scenes;
      const bands = { type: "bar", orientation: "h", y: sc.map(() => `${name} scenes`), base: sc.map((s) => (s.start_frame - 1) / per),
        x: sc.map((s) => (s.end_frame - s.start_frame + 1) / per), marker: { color: sc.map((s) => GM.COLORS[s.emotion || "none"]), line: { color: "#fff", width: 2 } },
        text: sc.map((s) => `${name} scene ${s.number}: ${s.emotion || "no face"}`), textposition: "inside", insidetextanchor: "middle",
        textfont: { color: sc.map((s) => (s.emotion ? "#fff" : "#1d1d1f")) }, hovertemplate: "%{text}<extra></extra>", showlegend: false };
      if (i === 0) rows.push(bands, strip); else rows.push(strip, bands);
    });
    const n = rows.length, layout = { margin: { l: 100, r: 20, t: 10, b: 45 }, showlegend: false, bargap: 0,
      xaxis: { title: { text: unit === "s" ? "time (s)" : "frame" }, range: [0, got.bins * w], anchor: `y${n}` } };
    rows.forEach((t, k) => {  // one row each, top to bottom
      const axis = k === 0 ? "y" : `y${k + 1}`, top = 1 - k / n, gap = 0.04;
      layout[k === 0 ? "yaxis" : `yaxis${k + 1}`] = { domain: [top - 1 / n + gap / 2, top - gap / 2], fixedrange: true };
      traces.push(Object.assign(t, { xaxis: "x", yaxis: axis }));
    });
    layout.xaxis.anchor = n === 1 ? "y" : `y${n}`;
    const plot = $("strips");
    plot.dataset.axis = got.axis;
    Plotly.react(plot, traces, layout, { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["autoScale2d", "lasso2d", "select2d"] });
  }

  async function show(picks) {
    const q = new URLSearchParams({ a: params.get("a"), b: params.get("b"), bins: String(Math.max(100, Math.min(2000, ($("strips").clientWidth || 1000) - 120))) });
    let got;
    try { got = await GM.api(`/api/v1/compare?${q}`); }
    catch (err) { showError(`Could not compare: ${err.message}`); return; }
    $("compare-result").hidden = false;
    $("axis-name").textContent = got.axis === "s" ? "time" : "frame number (a recording without a frame rate)";
    const cards = got.sides.map(summary);
    $("summaries").replaceChildren(...cards);
    got.sides.forEach((side, i) => agreementOf(side, cards[i]));
    $("scene-tables").replaceChildren(...got.sides.map((s, i) => sceneTable(s, i, got.axis)));
    drawStrips(got);
    document.title = `Compare ${got.sides.map((s) => s.recording.title).join(" and ")} · groupmood`;
  }

  const picks = { a: parse(params.get("a")), b: parse(params.get("b")) };
  setupPickers(picks);
  if (picks.a && picks.b) show(picks);
  else if ((params.get("a") && !picks.a) || (params.get("b") && !picks.b)) {
    showError("Name each side by id: ?a=RECORDING[:ANALYSIS]&b=RECORDING[:ANALYSIS], e.g. ?a=12&b=12:40; or choose them above.");
  }
})();
