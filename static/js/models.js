// The models page: every model (GET /api/v1/models) with its kind, parent, site and score; export
// (GET /api/v1/models/{name}/file), remove (DELETE, after a second click), and sites' defaults
// (PUT /api/v1/sites/{site}/model).
"use strict";
(() => {
  const $ = (x) => document.getElementById(x);
  const pct = (x) => (x == null ? "–" : `${(100 * x).toFixed(1)}%`);

  function say(text, error = false) {
    $("status").textContent = error ? "" : text;
    $("error").hidden = !error; $("error").textContent = error ? text : "";
  }

  function size(bytes) {
    if (bytes == null) return "–";
    if (bytes < 1024) return `${bytes} B`;
    if (bytes < 1024 * 1024) return `${(bytes / 1024).toFixed(1)} KB`;
    return `${(bytes / 1024 / 1024).toFixed(1)} MB`;
  }

  function when(iso) {  // an ISO time with or without its zone
    return /(?:[zZ]|[+-]\d\d:?\d\d)$/.test(iso) ? new Date(iso).toLocaleString() : GM.date(iso);
  }

  function scoreCell(m) {
    const td = GM.el("td", { class: "num score" });
    const s = m.score;
    if (!s) { td.textContent = "–"; return td; }
    const adapted = s.adapted || null, parent = s.parent || null;
    if (adapted && adapted.balanced_valence != null) {
      td.append(GM.el("strong", { text: pct(adapted.balanced_valence) }));
      if (parent && parent.balanced_valence != null) td.append(GM.el("div", { class: "help", text: `parent ${pct(parent.balanced_valence)}` +
        (s.gain != null ? ` · gain ${s.gain >= 0 ? "+" : "−"}${Math.abs(100 * s.gain).toFixed(1)} points` : "") }));
      const n = s.labels != null ? s.labels : adapted.n;
      if (n != null) td.append(GM.el("div", { class: "help", text: `${n} labels${s.people != null ? `, ${s.people} people` : ""}` }));
    } else {  // a trained model's own figures
      const parts = Object.entries(s).filter(([, v]) => typeof v === "number").map(([k, v]) => `${k.replace(/_/g, " ")} ${v <= 1 ? pct(v) : v}`);
      td.textContent = parts.length ? parts.join(" · ") : "–";
    }
    td.title = "cross-validated balanced valence accuracy on the site's labels";
    return td;
  }

  function actions(m, sites) {
    const td = GM.el("td", { class: "actions" });
    if (m.bundled) return td;
    td.append(GM.el("a", { class: "button secondary export", href: `/api/v1/models/${encodeURIComponent(m.name)}/file`, download: `${m.name}.pt`, text: "Export" }));
    if (m.site && sites.has(m.site)) {
      const use = GM.el("button", { type: "button", class: "secondary use-default", text: `Use as ${m.site}'s default` });
      use.addEventListener("click", () => setDefault(m.site, m.name));
      td.append(use);
    }
    const remove = GM.el("button", { type: "button", class: "secondary remove", text: "Remove" });
    const sure = GM.el("button", { type: "button", class: "danger confirm-remove", text: `Remove ${m.name} for good`, hidden: "" });
    const keep = GM.el("button", { type: "button", class: "secondary keep", text: "Keep it", hidden: "" });
    remove.addEventListener("click", () => { remove.hidden = true; sure.hidden = false; keep.hidden = false; sure.focus(); });
    keep.addEventListener("click", () => { remove.hidden = false; sure.hidden = true; keep.hidden = true; remove.focus(); });
    sure.addEventListener("click", () => removeModel(m.name));
    td.append(remove, sure, keep);
    return td;
  }

  function nameCell(m) {
    const td = GM.el("td", {}, GM.el("code", { text: m.name }));
    const li = [...document.querySelectorAll("#model-what li")].find((x) => x.dataset.model === m.name);
    const what = m.description || (li ? li.textContent : "");
    if (what) td.append(GM.el("div", { class: "help", text: what }));
    if (m.used_by && m.used_by.length) td.append(GM.el("div", { class: "help used-by", text: `default of ${m.used_by.join(", ")}` }));
    return td;
  }

  async function load() {
    let rows;
    try { rows = (await GM.api("/api/v1/models")).data; } catch (err) { say(`Could not list the models: ${err.message}`, true); return; }
    const sites = new Set([...document.querySelectorAll("#sites tr[data-site]")].map((tr) => tr.dataset.site));
    const body = $("models"); body.replaceChildren();
    for (const m of rows) {
      const kind = m.bundled ? "bundled" : m.kind || "registered";
      const site = m.site ? GM.el("a", { href: `/sites/${encodeURIComponent(m.site)}/label`, text: m.site }) : GM.el("span", { text: "–" });
      body.append(GM.el("tr", { "data-model": m.name, "data-kind": kind },
        nameCell(m), GM.el("td", {}, GM.el("span", { class: `kind ${kind}`, text: kind })),
        GM.el("td", { text: m.parent || "–" }), GM.el("td", {}, site), scoreCell(m),
        GM.el("td", { class: "num", text: size(m.size_bytes) }),
        GM.el("td", { text: m.created_at ? when(m.created_at) : "–" }), actions(m, sites)));
    }
    for (const select of document.querySelectorAll("select.site-default")) {  // models registered since the page was made
      for (const m of rows) if (![...select.options].some((o) => o.value === m.name)) select.append(GM.el("option", { value: m.name, text: m.name }));
    }
  }

  async function setDefault(site, model) {
    try {
      await GM.api(`/api/v1/sites/${encodeURIComponent(site)}/model`, { method: "PUT", headers: { "Content-Type": "application/json" }, body: JSON.stringify({ model: model || null }) });
      const select = document.querySelector(`select.site-default[data-site="${CSS.escape(site)}"]`);
      if (select) select.value = model || "";
      say(model ? `${site} now reads with ${model} when an upload or stream names no model.` : `${site} reads with the standard model again.`);
    } catch (err) { say(`Could not set the default model of ${site}: ${err.message}`, true); }
  }

  async function removeModel(name) {
    try {
      await GM.api(`/api/v1/models/${encodeURIComponent(name)}`, { method: "DELETE" });
      say(`${name} is removed. Analyses made with it keep their results.`);
      for (const select of document.querySelectorAll("select.site-default")) for (const o of [...select.options]) if (o.value === name && !o.selected) o.remove();
      load();
    } catch (err) { say(`Could not remove ${name}: ${err.message}`, true); load(); }
  }

  for (const b of document.querySelectorAll("button.save-default")) {
    b.addEventListener("click", () => {
      const select = document.querySelector(`select.site-default[data-site="${CSS.escape(b.dataset.site)}"]`);
      setDefault(b.dataset.site, select.value);
    });
  }
  load();
})();
