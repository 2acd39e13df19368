// Labels from staff on the recording page: label the inspector's frame, one of its faces or its
// scene by keyboard; import and export the labels (the CSV/xlsx `groupmood evaluate` reads); and
// how every analysis of the recording agrees with them. The frame shown comes from timeline.js
// (the "gm:frame" event); labels are stored by the REST API (/api/v1/recordings/{id}/labels).
"use strict";
(() => {
  const id = document.getElementById("page").dataset.recording;
  const $ = (x) => document.getElementById(x);
  const base = `/api/v1/recordings/${id}`;
  const EMOTIONS = GM.EMOTIONS, VALENCE_OF = GM.VALENCE_OF, labelBadge = GM.labelBadge;
  const VALENCE_KEYS = { p: "positive", u: "neutral", n: "negative" };
  const KEYS = Object.assign({}, VALENCE_KEYS, Object.fromEntries(EMOTIONS.map((e, i) => [String(i + 1), e])));
  const SAME_FACE = 0.5;  // as the server's FACE_MATCH_IOU: a label names the face its box overlaps this much
  const AUTHOR_KEY = "groupmood-label-author";
  let shown = null, labels = [], target = { kind: "frame", face: 0 }, recording = null, agreementTimer = null;

  const valence = (label) => VALENCE_OF[label] || label;
  const iou = (a, b) => {
    const w = Math.min(a.x + a.w, b.x + b.w) - Math.max(a.x, b.x), h = Math.min(a.y + a.h, b.y + b.h) - Math.max(a.y, b.y);
    return w <= 0 || h <= 0 ? 0 : (w * h) / (a.w * a.h + b.w * b.h - w * h);
  };
  const author = () => $("label-author").value.trim();
  const pct = (x) => (x == null ? "–" : `${(100 * x).toFixed(1)}%`);

  function say(text, error = false) {
    const box = $("label-status"); box.textContent = text; box.classList.toggle("error", error);
  }

  // ---- what the shown frame's labels are ------------------------------------------------------

  function matchFace(lab, faces) {  // the face whose box overlaps the label's most, by SAME_FACE or more
    let best = -1, most = SAME_FACE;
    faces.forEach((f, i) => { const o = iou(lab.box, f); if (o >= most) { best = i; most = o; } });
    return best;
  }

  function onFrame(lab, n) { return lab.frame_start <= n && n <= lab.frame_end; }

  function currentOf(kind, n, face) {  // the latest label of a target (the one that counts)
    const found = labels.filter((l) => l.kind === kind && onFrame(l, n) &&
      (kind !== "face" || matchFace(l, [shown.frame.faces[face]].filter(Boolean)) === 0));
    return found.length ? found[found.length - 1] : null;
  }

  function sceneLabel() {
    const s = shown.scene;
    if (!s) return null;
    const found = labels.filter((l) => l.kind === "span" && l.frame_start === s.start_frame && l.frame_end === s.end_frame);
    return found.length ? found[found.length - 1] : null;
  }

  function render() {
    if (!shown) return;
    const n = shown.number, faces = shown.frame.faces;
    if (target.kind === "face" && !faces[target.face]) target = { kind: "frame", face: 0 };
    if (target.kind === "scene" && !shown.scene) target = { kind: "frame", face: 0 };
    for (const b of document.querySelectorAll("#label-targets button")) {
      b.setAttribute("aria-pressed", String(b.dataset.kind === target.kind));
    }
    $("target-frame").textContent = `Frame ${n}`;
    $("target-face").textContent = faces.length ? `Face ${target.kind === "face" ? target.face + 1 : 1} of ${faces.length}` : "No face";
    $("target-face").disabled = !faces.length;
    $("target-scene").textContent = shown.scene ? `Scene ${shown.scene.number} (frames ${shown.scene.start_frame}–${shown.scene.end_frame})` : "No scene";
    $("target-scene").disabled = !shown.scene;
    // what this frame carries
    const parts = [];
    const frameLab = currentOf("frame", n), span = labels.filter((l) => l.kind === "span" && onFrame(l, n)).pop();
    parts.push(GM.el("span", { text: "This frame: " }), frameLab ? labelBadge(frameLab.label) : GM.el("span", { class: "kv", text: "not labelled" }));
    if (span) parts.push(GM.el("span", { text: ` · span ${span.frame_start}–${span.frame_end}: ` }), labelBadge(span.label));
    faces.forEach((_, i) => {
      const lab = currentOf("face", n, i);
      if (lab) parts.push(GM.el("span", { text: ` · face ${i + 1}: ` }), labelBadge(lab.label));
    });
    $("label-current").replaceChildren(...parts);
    $("label-current").dataset.frame = String(n);  // the frame these labels are of
    drawBoxes();
    decorateFaceList();
    renderCounter();
  }

  function renderCounter() {
    const by = { frame: 0, face: 0, span: 0 }, byLabel = {};
    for (const l of labels) { by[l.kind] += 1; byLabel[l.label] = (byLabel[l.label] || 0) + 1; }
    const frames = new Set();
    for (const l of labels) if (l.kind !== "face") for (let k = l.frame_start; k <= l.frame_end; k++) frames.add(k);
    $("label-counter").textContent = `${labels.length} label${labels.length === 1 ? "" : "s"}: ${by.frame} frame, ` +
      `${by.face} face, ${by.span} scene/span · ${frames.size} frame${frames.size === 1 ? "" : "s"} labelled`;
    const chips = $("label-classes"); chips.replaceChildren();
    for (const name of [...EMOTIONS, "positive", "negative"]) {
      if (!byLabel[name]) continue;
      const b = labelBadge(name); b.textContent = `${name} ${byLabel[name]}`; chips.append(b, " ");
    }
  }

  function frameOverlay() {  // boxes over the inspector's picture, to pick a face by clicking it
    let layer = $("label-boxes");
    if (layer) return layer;
    const img = $("frame-image"), wrap = GM.el("div", { class: "label-frame" });
    img.replaceWith(wrap);
    layer = GM.el("div", { id: "label-boxes", class: "label-boxes" });
    wrap.append(img, layer);
    img.addEventListener("load", drawBoxes);
    window.addEventListener("resize", drawBoxes);
    return layer;
  }

  function drawBoxes() {
    const layer = frameOverlay(), img = $("frame-image");
    layer.replaceChildren();
    if (!shown) return;
    const scale = img.clientWidth / (img.naturalWidth || shown.recording.width || 1);  // boxes are in the frame's pixels
    const place = (node, b) => {
      node.style.left = `${b.x * scale}px`; node.style.top = `${b.y * scale}px`;
      node.style.width = `${b.w * scale}px`; node.style.height = `${b.h * scale}px`;
    };
    const faces = shown.frame.faces;
    faces.forEach((f, i) => {
      const lab = currentOf("face", shown.number, i);
      const box = GM.el("button", { type: "button", class: "label-box", "data-face": String(i),
        "aria-label": `Pick face ${i + 1}${lab ? ` (labelled ${lab.label})` : ""}`, title: `Face ${i + 1}: click to label it` });
      box.classList.toggle("picked", target.kind === "face" && target.face === i);
      if (lab) box.append(GM.el("span", { class: `tag ${valence(lab.label)}`, text: lab.label }));
      place(box, f);
      box.addEventListener("click", () => pickFace(i));
      layer.append(box);
    });
    for (const lab of labels.filter((l) => l.kind === "face" && l.frame_start === shown.number)) {
      if (matchFace(lab, faces) >= 0) continue;  // a labelled face this analysis did not find
      const box = GM.el("div", { class: "label-box lost", title: `A face labelled ${lab.label} that this analysis did not find` });
      box.append(GM.el("span", { class: `tag ${valence(lab.label)}`, text: lab.label }));
      place(box, lab.box);
      layer.append(box);
    }
  }

  function decorateFaceList() {
    document.querySelectorAll("#face-list li").forEach((li, i) => {
      if (!shown.frame.faces[i]) return;
      li.classList.add("pickable");
      li.classList.toggle("picked", target.kind === "face" && target.face === i);
      li.title = `Click (or Shift+${i + 1}) to label face ${i + 1}`;
      li.onclick = () => pickFace(i);  // a property, not an attribute: no inline script
    });
  }

  function pickFace(i) {
    if (!shown || !shown.frame.faces[i]) return;
    target = { kind: "face", face: i };
    render();
  }

  // ---- giving and removing labels ---------------------------------------------------------------

  function targetBody() {
    const n = shown.number;
    if (target.kind === "scene") return { kind: "span", frame_start: shown.scene.start_frame, frame_end: shown.scene.end_frame };
    if (target.kind === "face") {
      const f = shown.frame.faces[target.face];
      return { kind: "face", frame_start: n, box: { x: Math.round(f.x), y: Math.round(f.y), w: Math.max(1, Math.round(f.w)), h: Math.max(1, Math.round(f.h)) } };
    }
    return { kind: "frame", frame_start: n };
  }

  async function give(label) {
    if (!shown) return;
    const body = Object.assign(targetBody(), { label, author: author() });
    try {
      const made = await GM.api(`${base}/labels`, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
      await reload();
      say(`${describeTarget(made)}: ${label}${made.replaced ? " (replaced your earlier label)" : ""}`);
      if (target.kind === "frame" && $("label-advance").checked && shown.number < shown.total) $("next").click();
    } catch (err) { say(`Could not store the label: ${err.message}`, true); }
  }

  async function remove() {
    if (!shown) return;
    const mine = (l) => l.author === author();
    const lab = target.kind === "scene" ? sceneLabel() : target.kind === "face" ? currentOf("face", shown.number, target.face) : currentOf("frame", shown.number);
    if (!lab) { say("Nothing to remove: this target has no label."); return; }
    if (!mine(lab)) { say(`That label is ${lab.author || "someone else"}'s; type that name above to remove it.`, true); return; }
    try {
      await GM.api(`${base}/labels/${lab.id}`, { method: "DELETE" });
      await reload();
      say(`${describeTarget(lab)}: label removed`);
    } catch (err) { say(`Could not remove the label: ${err.message}`, true); }
  }

  function describeTarget(l) {
    if (l.kind === "span") return `Frames ${l.frame_start}–${l.frame_end}`;
    if (l.kind === "face") return `A face of frame ${l.frame_start}`;
    return `Frame ${l.frame_start}`;
  }

  async function reload() {
    try { labels = (await GM.api(`${base}/labels`)).data; } catch (err) { say(`Could not load the labels: ${err.message}`, true); }
    render();
    clearTimeout(agreementTimer);
    agreementTimer = setTimeout(loadAgreement, 250);
  }

  // ---- agreement of every analysis, side by side --------------------------------------------------

  function settingsLine(s) {
    return [s.method, s.beta != null ? `β=${s.beta}` : null, s.fusion, s.model,
            s.smooth_tau_s != null ? (s.smooth_tau_s > 0 ? `smoothing ${s.smooth_tau_s} s` : "no smoothing") : null]
      .filter(Boolean).join(", ");
  }

  function confusionTable(confusion) {
    const cols = ["positive", "neutral", "negative", "none"];
    const table = GM.el("table", { class: "confusion" });
    table.append(GM.el("caption", { text: "Confusion: rows are the labels, columns what the analysis said" }));
    const head = GM.el("tr", {}, GM.el("th", { text: "label \\ said" }));
    for (const c of cols) head.append(GM.el("th", { scope: "col", text: c === "none" ? "no face" : c }));
    table.append(GM.el("thead", {}, head));
    const body = GM.el("tbody");
    for (const t of ["positive", "neutral", "negative"]) {
      const tr = GM.el("tr", {}, GM.el("th", { scope: "row", text: t }));
      for (const c of cols) {
        const td = GM.el("td", { text: String(confusion[t][c]), "data-truth": t, "data-said": c });
        if (t === c && confusion[t][c]) td.classList.add("hit");
        tr.append(td);
      }
      body.append(tr);
    }
    table.append(body);
    return table;
  }

  function scenesTable(scenes) {
    const table = GM.el("table", { class: "scene-scores" });
    table.append(GM.el("thead", {}, GM.el("tr", {}, ...["scene", "frames", "said", "labelled", "agree"].map((t) => GM.el("th", { scope: "col", text: t })))));
    const body = GM.el("tbody");
    for (const s of scenes) {
      body.append(GM.el("tr", { "data-scene": String(s.number) },
        GM.el("td", { text: String(s.number) }), GM.el("td", { text: `${s.start_frame}–${s.end_frame}` }),
        GM.el("td", {}, GM.badge(s.predicted)), GM.el("td", {}, s.labelled ? GM.badge(s.labelled) : GM.el("span", { class: "kv", text: "–" })),
        GM.el("td", { class: "accuracy", text: s.frames_labelled ? `${pct(s.accuracy)} (${s.frames_correct}/${s.frames_labelled})` : "–" })));
    }
    table.append(body);
    return table;
  }

  async function loadAgreement() {
    let got;
    try { got = await GM.api(`${base}/agreement`); } catch (err) { say(`Could not score the analyses: ${err.message}`, true); return; }
    const box = $("agreement"); box.replaceChildren();
    $("agreement-empty").hidden = got.frames_labelled > 0;
    if (got.faces && got.faces.labelled) {
      const f = got.faces;
      $("face-agreement").textContent = `Face labels (against the faces of the current analysis): ${f.matched} of ${f.labelled} ` +
        `found again; valence agrees for ${pct(f.valence_accuracy)}` + (f.emotions_labelled ? `, emotion for ${pct(f.emotion_accuracy)} of ${f.emotions_labelled}` : "") + ".";
    } else $("face-agreement").textContent = "";
    if (!got.frames_labelled) return;
    for (const a of got.data) {
      const card = GM.el("article", { class: "card agreement-card", "data-analysis": String(a.id) });
      card.append(GM.el("h3", { text: `Analysis ${a.id}${a.current ? " (shown)" : ""}` }),
        GM.el("div", { class: "kv", text: `${settingsLine(a.settings)} · ${GM.date(a.created_at)}` }),
        GM.el("div", { class: "big accuracy", text: pct(a.accuracy) }),
        GM.el("div", { class: "kv", text: `of ${a.frames_labelled} labelled frames agree (${a.frames_correct})` }),
        GM.el("div", { class: "kv" }, GM.el("span", { text: "Whole recording: said " }), GM.badge(a.video_predicted),
              GM.el("span", { text: ", labelled " }), a.video_labelled ? GM.badge(a.video_labelled) : GM.el("span", { text: "–" })),
        confusionTable(a.confusion), scenesTable(a.scenes));
      box.append(card);
    }
    if (got.data.length > 1) {
      const [a, b] = got.data;
      $("agreement-compare").href = `/compare?a=${id}:${a.id}&b=${id}:${b.id}`;
      $("agreement-compare").hidden = false;
    }
  }

  // ---- files ---------------------------------------------------------------------------------------

  async function importFile(file) {
    const replace = $("label-replace").checked;
    const q = new URLSearchParams({ replace: String(replace), author: author() });
    try {
      const got = await GM.api(`${base}/labels/import?${q}`, { method: "POST", body: file });
      await reload();
      say(`Imported ${got.added} label${got.added === 1 ? "" : "s"} from ${file.name}` + (got.removed ? ` (removed ${got.removed} first)` : "") + `; ${got.count} now.`);
    } catch (err) { say(`Could not import ${file.name}: ${err.message}`, true); }
    $("label-file").value = "";
  }

  // ---- wiring ------------------------------------------------------------------------------------

  function setup() {
    if (setup.done) return;
    setup.done = true;
    $("label-author").value = localStorage.getItem(AUTHOR_KEY) || "";
    $("label-author").addEventListener("change", () => localStorage.setItem(AUTHOR_KEY, author()));
    $("target-frame").addEventListener("click", () => { target = { kind: "frame", face: 0 }; render(); });
    $("target-face").addEventListener("click", () => pickFace(target.kind === "face" ? (target.face + 1) % shown.frame.faces.length : 0));
    $("target-scene").addEventListener("click", () => { target = { kind: "scene", face: 0 }; render(); });
    for (const b of document.querySelectorAll("#label-keys button[data-label]")) b.addEventListener("click", () => give(b.dataset.label));
    $("label-remove").addEventListener("click", remove);
    $("labels-csv").href = `${base}/labels.csv`;
    $("labels-xlsx").href = `${base}/labels.xlsx`;
    $("label-file").addEventListener("change", () => { const f = $("label-file").files[0]; if (f) importFile(f); });
    // the section shows when the inspector does (a re-analysis hides both until it is done)
    new MutationObserver(() => { $("labels-section").hidden = $("inspector-section").hidden; })
      .observe($("inspector-section"), { attributes: true, attributeFilter: ["hidden"] });
    document.addEventListener("keydown", onKey);
  }

  function onKey(e) {
    if (!shown || $("labels-section").hidden) return;
    const tag = e.target.tagName;
    if (tag === "INPUT" || tag === "SELECT" || tag === "TEXTAREA" || e.ctrlKey || e.metaKey || e.altKey) return;
    const digit = /^Digit([1-9])$/.exec(e.code || "");
    if (e.shiftKey && digit) { e.preventDefault(); pickFace(Number(digit[1]) - 1); return; }
    if (e.shiftKey) return;
    const key = e.key.toLowerCase();
    if (KEYS[key]) { e.preventDefault(); give(KEYS[key]); return; }
    if (key === "f") { target = { kind: "frame", face: 0 }; render(); }
    else if (key === "g" && shown.frame.faces.length) pickFace(target.kind === "face" ? (target.face + 1) % shown.frame.faces.length : 0);
    else if (key === "s" && shown.scene) { target = { kind: "scene", face: 0 }; render(); }
    else if (key === "delete" || key === "backspace") { e.preventDefault(); remove(); }
  }

  document.addEventListener("gm:frame", (ev) => {
    const first = shown === null;
    const analysed = recording !== ev.detail.recording;  // a new load: a new analysis may be shown
    shown = ev.detail; recording = ev.detail.recording;
    setup();
    $("labels-section").hidden = false;
    if (first) reload(); else { render(); if (analysed) loadAgreement(); }
  });
})();
