// The label page's "The site's recordings": analyse them again with a model (the site's own, once
// adapted: label_site.js picks it in #use-model), compare their two latest analyses, and make a
// model the site's default (PUT /api/v1/sites/{site}/model).
"use strict";
(() => {
  const $ = (x) => document.getElementById(x);
  const site = $("page").dataset.site;
  const siteUrl = `/api/v1/sites/${encodeURIComponent(site)}`;
  const plural = (n, word) => `${n} ${word}${n === 1 ? "" : "s"}`;
  let siteModel = null;

  function modelOf(rec) { return (rec.settings && rec.settings.model) || "the method's default"; }

  async function loadRecordings() {
    let rows = [];
    try { rows = (await GM.api(`/api/v1/recordings?site=${encodeURIComponent(site)}&limit=500`)).data; }
    catch (err) { $("use-status").textContent = `Could not list the site's recordings: ${err.message}`; return; }
    const body = $("site-recordings"), boxes = [...body.querySelectorAll("input.pick")];
    const chosen = boxes.length ? new Set(boxes.filter((b) => b.checked).map((b) => b.dataset.id)) : null;  // kept across refreshes
    body.replaceChildren();
    for (const rec of rows) {
      const pick = GM.el("input", { type: "checkbox", class: "pick", "data-id": String(rec.id), "aria-label": `Choose ${rec.title}` });
      pick.checked = chosen ? chosen.has(String(rec.id)) : rec.status === "done";
      const analyses = GM.el("td", { class: "analyses" });
      body.append(GM.el("tr", { "data-id": String(rec.id), "data-status": rec.status },
        GM.el("td", {}, pick), GM.el("td", {}, GM.el("a", { href: `/recordings/${rec.id}`, text: rec.title || `recording ${rec.id}` })),
        GM.el("td", { text: GM.date(rec.created_at) }), GM.el("td", { class: "status", text: rec.status }),
        GM.el("td", { class: "model", text: modelOf(rec) }), analyses));
      if (rec.status === "done") fillAnalyses(rec, analyses);
    }
    if (!rows.length) body.append(GM.el("tr", {}, GM.el("td", { colspan: "6", class: "empty", text: "No recording of this site." })));
    if (rows.some((r) => r.status === "queued" || r.status === "running")) {
      clearTimeout(loadRecordings.timer); loadRecordings.timer = setTimeout(loadRecordings, 2000);
    }
  }

  async function fillAnalyses(rec, cell) {
    let rows = [];
    try { rows = (await GM.api(`/api/v1/recordings/${rec.id}/analyses?frame_emotions=false`)).data; } catch (err) { return; }
    cell.append(GM.el("span", { text: String(rows.length) }));
    if (rows.length > 1) {
      cell.append(" · ", GM.el("a", { class: "compare", href: `/compare?a=${rec.id}:${rows[1].id}&b=${rec.id}:${rows[0].id}`,
        text: "compare the two latest" }));
    }
  }

  async function reanalyzeChosen() {
    const model = $("use-model").value;
    const ids = [...document.querySelectorAll("#site-recordings input.pick:checked")].map((b) => b.dataset.id);
    if (!ids.length) { $("use-status").textContent = "Choose a recording first."; return; }
    const failed = [];
    for (const id of ids) {
      try {
        await GM.api(`/api/v1/recordings/${id}/reanalyze`, { method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ model }) });
      } catch (err) { failed.push(`recording ${id}: ${err.message}`); }
    }
    $("use-status").textContent = failed.length ? `Could not re-analyse ${failed.join("; ")}` :
      `${plural(ids.length, "recording")} queued for analysis with ${model}.`;
    loadRecordings();
  }

  async function loadSiteModel() {
    try {
      const found = (await GM.api("/api/v1/sites")).data.find((s) => s.name === site);
      siteModel = found ? found.model : undefined;
    } catch (err) { siteModel = undefined; }
    $("site-default").textContent = siteModel ? siteModel : siteModel === null ? "none (the standard model)" : "–";
  }

  async function makeDefault() {
    const model = $("use-model").value;
    try {
      const got = await GM.api(`${siteUrl}/model`, { method: "PUT", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ model }) });
      siteModel = got && "model" in got ? got.model : model;
      $("site-default").textContent = siteModel || "none (the standard model)";
      $("use-status").textContent = `${site} now reads with ${siteModel} when an upload or stream names no model.`;
    } catch (err) { $("use-status").textContent = `Could not set the site's default: ${err.message}`; }
  }

  $("reanalyze-chosen").addEventListener("click", reanalyzeChosen);
  $("make-default").addEventListener("click", makeDefault);
  loadRecordings();
  loadSiteModel();
})();
