// Teach it a site: label the faces the server picks (GET /api/v1/sites/{site}/to-label), one key a
// face, each label saved at once as a face label of its recording (POST /api/v1/recordings/{id}/labels);
// then adapt the reader to the site (a worker job: POST /api/v1/sites/{site}/adaptations, followed by
// GET /api/v1/adaptations/{id}). Using the model it registers: static/js/site_recordings.js.
"use strict";
(() => {
  const $ = (x) => document.getElementById(x);
  const site = $("page").dataset.site;
  const siteUrl = `/api/v1/sites/${encodeURIComponent(site)}`;
  const EMOTIONS = GM.EMOTIONS;  // the engine's order: 1 angry … 7 neutral
  const VALENCE_KEYS = { p: "positive", u: "neutral", n: "negative" };
  const VALENCE_OF = GM.VALENCE_OF;
  const KEYS = Object.assign({}, VALENCE_KEYS, Object.fromEntries(EMOTIONS.map((e, i) => [String(i + 1), e])));
  const AUTHOR_KEY = "groupmood-label-author";  // as on the recording page (labels.js)
  const PAGE = 60;  // faces a load asks for
  const POLL_MS = 1000;
  let faces = [];  // the candidates shown, in order; each keeps .label / .labelId once labelled here
  let counts = {}, labelled = 0;
  const done = [];  // labels given on this page, newest last: Backspace undoes them
  let job = null, pollTimer = null, models = [];

  const valence = (label) => VALENCE_OF[label] || label;
  const author = () => $("label-author").value.trim();
  const pct = (x) => (x == null ? "–" : `${(100 * x).toFixed(1)}%`);
  const plural = (n, word) => `${n} ${word}${n === 1 ? "" : "s"}`;
  const keyOf = (c) => `${c.recording_id}:${c.frame}:${c.box.x},${c.box.y},${c.box.w},${c.box.h}`;

  function say(text, error = false) {
    const box = $("label-status"); box.textContent = text; box.classList.toggle("error", error);
  }
  function showError(text) { const box = $("error"); box.hidden = !text; box.textContent = text || ""; }

  const labelBadge = (label, extra = "") => GM.labelBadge(label, `${label}${extra}`);

  // ---- the counter --------------------------------------------------------------------------------

  function renderCounts() {
    $("label-total").textContent = `${plural(labelled, "face")} labelled at this site`;
    const chips = $("label-classes"); chips.replaceChildren();
    for (const name of [...EMOTIONS, "positive", "negative"]) {
      if (!counts[name]) continue;
      const chip = labelBadge(name, ` ${counts[name]}`);
      chip.dataset.label = name;
      chips.append(chip, " ");
    }
    const valences = new Set(Object.entries(counts).filter(([, n]) => n > 0).map(([l]) => valence(l)));
    $("adapt-hint").textContent = labelled
      ? `${plural(labelled, "label")} of ${plural(valences.size, "valence")} so far.`
      : "Label some faces first: the job needs faces of more than one valence, from several people.";
  }

  function count(label, by) {
    counts[label] = Math.max(0, (counts[label] || 0) + by);
    labelled = Math.max(0, labelled + by);
  }

  // ---- the grid -----------------------------------------------------------------------------------

  function card(c, i) {
    const li = GM.el("li", { class: "face-card", tabindex: "0", "data-i": String(i), "data-recording": String(c.recording_id),
      "data-frame": String(c.frame), "data-suggestion": c.suggestion || "" });
    const img = GM.el("img", { src: c.crop_url, alt: `A face in frame ${c.frame} of recording ${c.recording_id}`, loading: "lazy", width: "120", height: "120" });
    const said = GM.el("div", { class: "said" }, GM.el("span", { class: "kv", text: "reads " }), labelBadge(c.suggestion || "none"));
    said.querySelector(".badge").classList.add("suggestion");
    const given = GM.el("div", { class: "given" });
    const where = [`recording ${c.recording_id}`, `frame ${c.frame}`];
    if (c.person != null) where.push(`person ${c.person}`);
    if (c.scene != null) where.push(`scene ${c.scene}`);
    li.title = `${where.join(", ")} · face ${c.height} px high` + (c.uncertainty != null ? ` · the reader's uncertainty ${c.uncertainty.toFixed(2)}` : "");
    li.append(img, said, given);
    li.addEventListener("click", () => li.focus());
    return li;
  }

  function renderCard(i) {
    const c = faces[i], li = $("faces").children[i];
    if (!li) return;
    const given = li.querySelector(".given");
    given.replaceChildren(...(c.label ? [GM.el("span", { class: "kv", text: "labelled " }), labelBadge(c.label)] : []));
    li.classList.toggle("labelled", Boolean(c.label));
    li.dataset.label = c.label || "";
    li.setAttribute("aria-label", `Face ${i + 1}: the reader says ${c.suggestion}` + (c.label ? `; labelled ${c.label}` : "; not labelled"));
  }

  function renderGrid(from = 0) {
    const list = $("faces");
    if (from === 0) list.replaceChildren();
    for (let i = from; i < faces.length; i++) { list.append(card(faces[i], i)); renderCard(i); }
    const open = faces.filter((c) => !c.label).length;
    $("shown-count").textContent = `${plural(faces.length, "face")} shown, ${open} not labelled yet`;
    $("faces-empty").hidden = faces.length > 0;
  }

  async function load(more = false) {
    const open = faces.filter((c) => !c.label).length;
    const limit = Math.min(500, more ? open + PAGE : PAGE);
    $("load-more").disabled = true;
    let got;
    try { got = await GM.api(`${siteUrl}/to-label?limit=${limit}`); }
    catch (err) {
      showError(err.status === 404 ? err.message : `Could not load the faces to label: ${err.message}`);
      $("load-more").disabled = false;
      return;
    }
    counts = Object.assign({}, got.counts || {});
    labelled = got.labelled != null ? got.labelled : Object.values(counts).reduce((a, b) => a + b, 0);
    renderCounts();
    const seen = new Set(faces.map(keyOf)), before = faces.length;
    for (const c of got.candidates) if (!seen.has(keyOf(c))) faces.push(c);
    renderGrid(more ? before : 0);
    const added = faces.length - before;
    $("load-more").disabled = false;
    if (!faces.length) {
      $("faces-empty").textContent = "No face to label: the site's recordings have no analysed face that is not labelled already. " +
        "Upload or stream recordings of this site, or analyse them, and their faces appear here.";
    } else if (more) {
      say(added ? `${plural(added, "more face")} to label.` : "No more faces to label: every face the site's analyses found is shown.");
    }
    if (!more) focusFace(firstOpen(0));
  }

  function firstOpen(from) {
    for (let i = from; i < faces.length; i++) if (!faces[i].label) return i;
    for (let i = 0; i < from && i < faces.length; i++) if (!faces[i].label) return i;
    return Math.min(from, faces.length - 1);
  }

  function focusFace(i) {
    const li = $("faces").children[i];
    if (li) li.focus();
  }

  function focused() {
    const li = document.activeElement;
    return li && li.classList && li.classList.contains("face-card") ? Number(li.dataset.i) : null;
  }

  function columns() {  // faces a row of the grid holds as laid out now
    const items = $("faces").children;
    if (!items.length) return 1;
    const top = items[0].offsetTop;
    let n = 0;
    while (n < items.length && items[n].offsetTop === top) n++;
    return Math.max(1, n);
  }

  // ---- giving and undoing labels ------------------------------------------------------------------

  function post(c, label) {
    const body = { kind: "face", frame_start: c.frame, box: c.box, label, author: author() };
    return GM.api(`/api/v1/recordings/${c.recording_id}/labels`,
                  { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
  }

  async function give(i, label) {
    const c = faces[i];
    if (!c) return;
    const before = c.label ? { label: c.label, id: c.labelId } : null;
    try {
      const made = await post(c, label);
      if (before && made.replaced) count(before.label, -1);
      count(label, +1);
      c.label = label; c.labelId = made.id;
      done.push({ i, label, id: made.id, before: made.replaced ? before : null });
      renderCard(i); renderCounts(); renderGrid(faces.length);  // refresh the "shown" line only
      say(`Face ${i + 1}: ${label}${made.replaced ? " (replaced your earlier label)" : ""}. Backspace undoes it.`);
      focusFace(firstOpen(i + 1));
    } catch (err) { say(`Could not save the label of face ${i + 1}: ${err.message}`, true); }
  }

  async function undo() {
    const last = done.pop();
    if (!last) { say("Nothing to undo: no label was given on this page yet."); return; }
    const c = faces[last.i];
    try {
      await GM.api(`/api/v1/recordings/${c.recording_id}/labels/${last.id}`, { method: "DELETE" });
      count(last.label, -1);
      c.label = null; c.labelId = null;
      if (last.before) {  // the label it had replaced comes back
        const made = await post(c, last.before.label);
        count(last.before.label, +1);
        c.label = last.before.label; c.labelId = made.id;
      }
      renderCard(last.i); renderCounts(); renderGrid(faces.length);
      say(`Face ${last.i + 1}: label ${last.label} undone${last.before ? ` (back to ${last.before.label})` : ""}.`);
      focusFace(last.i);
    } catch (err) { done.push(last); say(`Could not undo the label of face ${last.i + 1}: ${err.message}`, true); }
  }

  function onKey(e) {
    const tag = e.target.tagName;
    if (tag === "INPUT" || tag === "SELECT" || tag === "TEXTAREA" || e.ctrlKey || e.metaKey || e.altKey) return;
    const key = e.key.length === 1 ? e.key.toLowerCase() : e.key;
    if (key === "Backspace") { e.preventDefault(); undo(); return; }
    if (tag === "BUTTON" && (key === " " || key === "Enter")) return;  // a button's own keys
    const i = focused();
    if (KEYS[key]) {
      e.preventDefault();
      if (i === null) { say("Choose a face first (click it, or Tab to it).", true); return; }
      give(i, KEYS[key]);
      return;
    }
    const moves = { ArrowRight: 1, ArrowLeft: -1, ArrowDown: columns(), ArrowUp: -columns() };
    if (moves[key] && faces.length) {
      e.preventDefault();
      const from = i === null ? 0 : i;
      focusFace(Math.max(0, Math.min(faces.length - 1, from + moves[key])));
    }
  }

  // ---- adapting -----------------------------------------------------------------------------------

  function line(score) {  // {balanced_valence, valence, emotion, n}
    return score || {};
  }

  function renderJob(a) {
    job = a;
    const running = a.status === "queued" || a.status === "running";
    $("adapt-run").hidden = !running && a.status !== "cancelled";
    $("adapt-start").disabled = running;
    $("adapt-cancel").hidden = !running;
    const p = Math.round(100 * (a.progress || 0));
    const bar = $("adapt-progress");
    bar.setAttribute("aria-valuenow", String(p));
    bar.querySelector("span").style.width = `${p}%`;
    const state = { queued: "waiting for the worker", running: `adapting · ${p}%`, done: "done", failed: "failed", cancelled: "cancelled" };
    $("adapt-state").textContent = `${state[a.status] || a.status}${a.attempt > 1 ? ` (attempt ${a.attempt})` : ""}`;
    const log = $("adapt-log"), lines = Array.isArray(a.log) ? a.log.join("\n") : (a.log || "");
    log.textContent = lines;
    log.scrollTop = log.scrollHeight;
    $("adapt-log-box").hidden = !lines;
    if (running || a.status === "failed") $("adapt-log-box").open = true;
    if (a.status === "done" && a.result) renderResult(a);
    else if (a.status === "failed") renderFailure(a);
    else if (a.status === "cancelled") $("adapt-result").hidden = true;
    if (running) { clearTimeout(pollTimer); pollTimer = setTimeout(poll, POLL_MS); }
  }

  function renderFailure(a) {
    const box = $("adapt-result");
    box.hidden = false; box.dataset.won = "false"; box.dataset.status = a.status;
    $("result-title").textContent = `Adaptation ${a.id}: not adapted, nothing registered`;
    $("result-decision").textContent = a.error || "The job failed; its log says where.";
    $("result-decision").className = "decision not-won";
    $("result-scores").hidden = true;
    $("result-facts").textContent = "";
  }

  function renderResult(a) {
    const r = a.result, won = Boolean(r.won && a.model);
    const box = $("adapt-result");
    box.hidden = false; box.dataset.won = String(won); box.dataset.status = a.status;
    $("adapt-run").hidden = true;
    $("result-title").textContent = `Adaptation ${a.id} · ${a.finished_at ? GM.date(a.finished_at) : ""}`;
    const decision = $("result-decision");
    decision.className = `decision ${won ? "won" : "not-won"}`;
    decision.replaceChildren();
    if (won) {
      decision.append(GM.el("strong", { text: "Registered as " }), GM.el("code", { id: "result-model", text: a.model }),
        GM.el("span", { text: `. ${r.reason || ""} ` }), GM.el("a", { href: "/models", text: "See it among the models" }));
    } else {
      decision.append(GM.el("strong", { text: "Nothing registered. " }), GM.el("span", { text: r.reason || "It did not read this site better than the model it started from." }));
    }
    const parent = line(r.parent), adapted = line(r.adapted);
    $("col-parent").textContent = a.parent || r.parent_name || "started from";
    $("col-adapted").textContent = won ? a.model : "adapted (not kept)";
    const rows = [
      ["balanced valence accuracy", parent.balanced_valence, adapted.balanced_valence, true],
      ["valence accuracy", parent.valence, adapted.valence, false],
      ["7-emotion accuracy (faces labelled with an emotion)", parent.emotion, adapted.emotion, false],
    ];
    if (r.by_recording) {
      rows.push(["balanced valence, leaving one recording out", r.by_recording[0].balanced_valence, r.by_recording[1].balanced_valence, false]);
    }
    const body = $("result-scores").querySelector("tbody"); body.replaceChildren();
    for (const [name, p, q, head] of rows) {
      const tr = GM.el("tr", { class: head ? "headline" : "" }, GM.el("th", { scope: "row", text: name }),
        GM.el("td", { class: "num", text: pct(p) }), GM.el("td", { class: "num", text: pct(q) }));
      body.append(tr);
    }
    const gain = r.gain != null ? `${r.gain >= 0 ? "+" : "−"}${Math.abs(100 * r.gain).toFixed(1)} points` : "–";
    body.append(GM.el("tr", { class: "gain" }, GM.el("th", { scope: "row", text: "gain in balanced valence accuracy" }),
      GM.el("td", { colspan: "2", class: "num", id: "result-gain", text: gain +
        (r.p_no_gain != null ? ` (chance it is no gain: ${(100 * r.p_no_gain).toFixed(0)}%)` : "") })));
    $("result-scores").hidden = false;
    const facts = [];
    if (r.labels != null) facts.push(plural(r.labels, "label"));
    if (r.people != null) facts.push(r.people === 1 ? "1 person" : `${r.people} people`);
    if (r.recordings != null) facts.push(plural(r.recordings, "recording"));
    if (r.counts) facts.push(Object.entries(r.counts).filter(([, n]) => n).map(([l, n]) => `${l} ${n}`).join(", "));
    $("result-facts").textContent = facts.length ? `Scored on ${facts.join(" · ")}.` : "";
    if (won) {
      if (![...$("use-model").options].some((o) => o.value === a.model)) $("use-model").append(GM.el("option", { value: a.model, text: a.model }));
      $("use-model").value = a.model;
    }
  }

  async function poll() {
    if (!job) return;
    try { renderJob(await GM.api(`/api/v1/adaptations/${job.id}`)); }
    catch (err) { $("adapt-state").textContent = `Could not follow the job: ${err.message}`; clearTimeout(pollTimer); pollTimer = setTimeout(poll, 3 * POLL_MS); }
  }

  async function start(e) {
    e.preventDefault();
    const body = {};
    if ($("adapt-parent").value) body.parent = $("adapt-parent").value;
    $("adapt-result").hidden = true;
    try {
      const a = await GM.api(`${siteUrl}/adaptations`, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
      $("adapt-log").textContent = "";
      $("adapt-log-box").open = true;
      renderJob(a);
    } catch (err) {
      $("adapt-run").hidden = true;
      $("adapt-state").textContent = "";
      const box = $("adapt-result"); box.hidden = false; box.dataset.won = "false";
      $("result-title").textContent = "Could not start";
      $("result-decision").textContent = err.message; $("result-decision").className = "decision not-won";
      $("result-scores").hidden = true; $("result-facts").textContent = "";
    }
  }

  async function cancel() {
    if (!job) return;
    try { renderJob(await GM.api(`/api/v1/adaptations/${job.id}/cancel`, { method: "POST" })); }
    catch (err) { $("adapt-state").textContent = `Could not cancel: ${err.message}`; }
  }

  async function latestJob() {  // a job running (or the last one) when the page opens
    try {
      const got = await GM.api(`${siteUrl}/adaptations`);
      const rows = got.data || got;
      if (rows && rows.length) renderJob(rows[0]);
    } catch (err) { /* the page works without it */ }
  }

  // ---- the models: an adapted one is no parent; the site's own is the one to use ----------------------

  async function loadModels() {
    try { models = (await GM.api("/api/v1/models")).data || []; } catch (err) { models = []; return; }
    const adapted = new Set(models.filter((m) => m.kind === "adapted").map((m) => m.name));
    for (const o of [...$("adapt-parent").options]) if (adapted.has(o.value)) o.remove();  // no adapter of an adapter
    const own = models.find((m) => m.kind === "adapted" && m.site === site);
    if (own && !job) $("use-model").value = own.name;
  }

  // ---- wiring ---------------------------------------------------------------------------------------

  $("label-author").value = localStorage.getItem(AUTHOR_KEY) || "";
  $("label-author").addEventListener("change", () => localStorage.setItem(AUTHOR_KEY, author()));
  for (const b of document.querySelectorAll("#label-keys button[data-label]")) {
    b.addEventListener("mousedown", (e) => e.preventDefault());  // the chosen face keeps the focus
    b.addEventListener("click", () => {
      const i = focused();
      if (i === null) { say("Choose a face first (click it, or Tab to it).", true); return; }
      give(i, b.dataset.label);
    });
  }
  $("label-undo").addEventListener("mousedown", (e) => e.preventDefault());
  $("label-undo").addEventListener("click", undo);
  $("load-more").addEventListener("click", () => load(true));
  $("adapt-form").addEventListener("submit", start);
  $("adapt-cancel").addEventListener("click", cancel);
  document.addEventListener("keydown", onKey);
  renderCounts();
  load();
  loadModels().then(latestJob);
})();
