// Recordings page: upload with progress, the list with live status, filters.
"use strict";
(() => {
  const form = document.getElementById("upload-form");
  const fileInput = document.getElementById("file");
  const drop = document.getElementById("dropzone");
  const button = document.getElementById("upload-button");
  const errorBox = document.getElementById("upload-error");
  const progressBox = document.getElementById("upload-progress");
  const statusLine = document.getElementById("upload-status");
  const bar = document.getElementById("upload-bar");
  let chosen = null;

  function choose(file) {
    chosen = file || null;
    document.getElementById("drop-label").textContent = chosen
      ? `${chosen.name} (${(chosen.size / 1048576).toFixed(1)} MB)` : "Drop a video here, or choose a file";
    button.disabled = !chosen;
    errorBox.hidden = true;
  }
  drop.addEventListener("click", () => fileInput.click());
  drop.addEventListener("keydown", (e) => { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); fileInput.click(); } });
  fileInput.addEventListener("change", () => choose(fileInput.files[0]));
  drop.addEventListener("dragover", (e) => { e.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (e) => { e.preventDefault(); drop.classList.remove("over"); choose(e.dataTransfer.files[0]); });

  form.addEventListener("submit", (e) => {
    e.preventDefault();
    if (!chosen) return;
    const data = new FormData();
    data.append("file", chosen, chosen.name);
    for (const name of ["site", "topic", "method", "beta", "fusion", "model", "smooth_tau_s"]) {
      const value = document.getElementById(name).value.trim();
      if (value) data.append(name, value);
    }
    const xhr = new XMLHttpRequest();  // XHR: fetch has no upload progress
    xhr.open("POST", "/api/v1/recordings");
    progressBox.hidden = false; errorBox.hidden = true; button.disabled = true;
    analysisStep.hidden = true; clearTimeout(follow.timer); bar.style.width = "0";
    xhr.upload.onprogress = (ev) => {
      if (!ev.lengthComputable) return;
      const pct = Math.round(100 * ev.loaded / ev.total);
      bar.style.width = `${pct}%`; statusLine.textContent = `Uploading ${chosen.name}: ${pct}%`;
    };
    xhr.onload = () => {
      let body = {};
      try { body = JSON.parse(xhr.responseText); } catch (err) { /* keep {} */ }
      if (xhr.status === 401) { GM.toLogin(); return; }
      if (xhr.status === 201) {
        bar.style.width = "100%"; statusLine.textContent = `Uploaded ${body.title}.`;
        choose(null); fileInput.value = ""; follow(body); refresh();
      } else {
        progressBox.hidden = true; errorBox.hidden = false; button.disabled = false;
        errorBox.textContent = `Upload failed: ${body.detail || xhr.statusText || "the server did not answer"}`;
      }
    };
    xhr.onerror = () => { progressBox.hidden = true; errorBox.hidden = false; button.disabled = false;
      errorBox.textContent = "Upload failed: the connection to the server was lost."; };
    xhr.send(data);
  });

  // the analysis of the recording just uploaded: its own bar, then a link to its timeline
  const analysisStep = document.getElementById("analysis-step");
  const analysisBar = document.getElementById("analysis-bar");
  const analysisLine = document.getElementById("analysis-status");
  function follow(rec) {
    analysisStep.hidden = false;
    const pct = rec.status === "done" ? 100 : Math.round(100 * (rec.progress || 0));
    analysisBar.style.width = `${pct}%`;
    const link = GM.el("a", { href: `/recordings/${rec.id}`, text: "open its timeline" });
    if (rec.status === "done") {
      analysisLine.replaceChildren(`Analysed “${rec.title}”: the group felt `, GM.badge(rec.emotion), " — ", link, ".");
    } else if (rec.status === "failed") {
      analysisLine.replaceChildren(`The analysis of “${rec.title}” failed: ${rec.error || "no reason given"}. `, link, ".");
    } else {
      const what = rec.status === "queued" ? "waiting for the worker" : `analysing… ${pct}%`;
      analysisLine.replaceChildren(`“${rec.title}”: ${what} — `, link, " to watch it fill.");
    }
    clearTimeout(follow.timer);
    if (rec.status === "queued" || rec.status === "running") {
      follow.timer = setTimeout(() => GM.api(`/api/v1/recordings/${rec.id}`).then(follow, () => {}), 1500);
    }
  }

  const tbody = document.getElementById("recordings");
  const siteFilter = document.getElementById("filter-site");
  function statusCell(rec) {
    const td = GM.el("td");
    if (rec.status === "running" || rec.status === "queued") {
      const pct = Math.round(100 * (rec.progress || 0));
      td.append(GM.el("div", { class: "status", text: rec.status === "queued" ? "queued" : `analysing… ${pct}%` }));
      const p = GM.el("div", { class: "progress", role: "progressbar", "aria-valuenow": String(pct),
                               "aria-valuemin": "0", "aria-valuemax": "100", "aria-label": `progress of ${rec.title}` });
      p.append(GM.el("span", { style: `width:${pct}%` }));
      td.append(p);
    } else if (rec.status === "failed") {
      td.append(GM.el("div", { class: "status failed", text: "failed" }), GM.el("div", { class: "help", text: rec.error || "" }));
    } else {
      td.append(GM.el("span", { class: "status", text: rec.status }));
    }
    return td;
  }
  const listStatus = document.getElementById("list-status");
  // "In history": unticked, the recording (a test stream, a rehearsal) is left out of history and site comparisons
  function historyCell(rec) {
    const box = GM.el("input", { type: "checkbox", class: "in-history", "aria-label": `count ${rec.title} in history` });
    box.checked = !rec.excluded;
    box.addEventListener("change", async () => {
      box.disabled = true;
      try {
        await GM.api(`/api/v1/recordings/${rec.id}`, { method: "PATCH", headers: { "Content-Type": "application/json" },
          body: JSON.stringify({ excluded: !box.checked }) });
        listStatus.textContent = box.checked ? `“${rec.title}” counts in history again.` : `“${rec.title}” is left out of history and site comparisons.`;
      } catch (err) { box.checked = !box.checked; listStatus.textContent = `Could not change “${rec.title}”: ${err.message}`; }
      box.disabled = false;
    });
    const td = GM.el("td", {}, box);
    if (rec.excluded) td.append(GM.el("span", { class: "help", text: " left out" }));
    return td;
  }
  const dialog = document.getElementById("delete-dialog");
  function deleteCell(rec) {
    const busy = rec.status === "running" || rec.status === "live";
    const button = GM.el("button", { type: "button", class: "secondary delete", "aria-label": `delete ${rec.title}`, text: "Delete" });
    if (busy) { button.disabled = true; button.title = "The worker is writing it: delete it once it has ended."; }
    button.addEventListener("click", () => askDelete(rec));
    return GM.el("td", {}, button);
  }
  function askDelete(rec) {
    const files = rec.kind === "live" ? "its key frames" : "its uploaded video and key frames";
    document.getElementById("delete-what").textContent =
      `“${rec.title}” (${rec.site || "no site"}, ${GM.date(rec.created_at)}): its ${rec.frames} analysed frames, ` +
      `${rec.scenes} scene${rec.scenes === 1 ? "" : "s"} and every analysis go from the database, and ${files} from the disk.`;
    dialog.dataset.id = String(rec.id);
    dialog.returnValue = "";
    dialog.showModal();
    dialog.onclose = async () => {
      if (dialog.returnValue !== "delete") return;
      try {
        await GM.api(`/api/v1/recordings/${rec.id}`, { method: "DELETE" });
        listStatus.textContent = `Deleted “${rec.title}” and its files.`;
      } catch (err) { listStatus.textContent = `Could not delete “${rec.title}”: ${err.message}`; }
      refresh();
    };
  }
  async function refresh() {
    const q = new URLSearchParams({ limit: "200" });
    if (siteFilter.value) q.set("site", siteFilter.value);
    const start = document.getElementById("filter-start").value, end = document.getElementById("filter-end").value;
    if (start) q.set("start", `${start}T00:00:00`);
    if (end) q.set("end", `${end}T23:59:59`);
    let page;
    try { page = await GM.api(`/api/v1/recordings?${q}`); document.getElementById("list-error").hidden = true; }
    catch (err) { const box = document.getElementById("list-error"); box.hidden = false; box.textContent = `Could not load recordings: ${err.message}`; return; }
    tbody.replaceChildren();
    if (!page.data.length) {
      const hint = siteFilter.value || start || end ? "No recording matches these filters."
        : "No recordings yet. Upload a video from the robot above, or start a live stream.";
      tbody.append(GM.el("tr", {}, GM.el("td", { colspan: "8", class: "empty", text: hint })));
    }
    for (const rec of page.data) {
      const link = GM.el("a", { href: `/recordings/${rec.id}`, text: rec.title || `recording ${rec.id}` });
      const tr = GM.el("tr", { "data-id": String(rec.id), "data-status": rec.status });
      tr.append(GM.el("td", {}, link, GM.el("div", { class: "help", text: rec.kind === "live" ? "live stream" : rec.original_name })));
      tr.append(GM.el("td", { text: rec.site || "–" }), GM.el("td", { text: GM.date(rec.created_at) }),
                GM.el("td", { text: GM.duration(rec.duration_s) }), statusCell(rec));
      tr.append(GM.el("td", {}, rec.status === "done" ? GM.mood(rec.emotion, rec.shares, { low: rec.low_confidence }) : GM.el("span", { class: "help", text: "–" })));
      tr.append(historyCell(rec), deleteCell(rec));
      tbody.append(tr);
    }
    const busy = page.data.some((r) => ["queued", "running", "live"].includes(r.status));
    clearTimeout(refresh.timer);
    refresh.timer = setTimeout(refresh, busy ? 1500 : 10000);
  }
  function labelSiteLink() {  // the chosen site's label page: teach the reader its faces (/sites/{site}/label)
    const link = document.getElementById("label-site"), site = siteFilter.value;
    link.hidden = !site;
    if (site) link.href = `/sites/${encodeURIComponent(site)}/label`;
  }
  async function loadSites() {
    const page = await GM.api("/api/v1/recordings?limit=500");
    const sites = [...new Set(page.data.map((r) => r.site).filter(Boolean))].sort();
    for (const s of sites) { siteFilter.append(GM.el("option", { value: s, text: s })); document.getElementById("site-list").append(GM.el("option", { value: s })); }
  }
  for (const id of ["filter-site", "filter-start", "filter-end"]) document.getElementById(id).addEventListener("change", refresh);
  siteFilter.addEventListener("change", labelSiteLink);
  loadSites().catch(() => {});
  refresh();
})();
