// History: scene emotions across recordings and days, per site.
"use strict";
(() => {
  const $ = (x) => document.getElementById(x);
  const VALENCES = ["positive", "neutral", "negative"];
  async function sites() {
    const page = await GM.api("/api/v1/recordings?limit=500");
    for (const s of [...new Set(page.data.map((r) => r.site).filter(Boolean))].sort()) $("site").append(GM.el("option", { value: s, text: s }));
  }
  async function load() {
    const q = new URLSearchParams({ limit: "5000" });
    for (const k of ["site", "emotion"]) if ($(k).value) q.set(k, $(k).value);
    if ($("start").value) q.set("start", `${$("start").value}T00:00:00`);
    if ($("end").value) q.set("end", `${$("end").value}T23:59:59`);
    let page;
    try { page = await GM.api(`/api/v1/scenes?${q}`); $("error").hidden = true; }
    catch (err) { $("error").hidden = false; $("error").textContent = `Could not load scenes: ${err.message}`; return; }
    const empty = page.data.length === 0;
    $("empty").hidden = !empty; $("chart-section").hidden = empty; $("table-section").hidden = empty;
    if (empty) return;
    const days = [...new Set(page.data.map((s) => s.recorded_at.slice(0, 10)))].sort();
    const traces = [...VALENCES, null].map((v) => ({
      type: "bar", name: v || "no face", x: days, marker: { color: GM.COLORS[v || "none"] },
      y: days.map((d) => page.data.filter((s) => s.recorded_at.startsWith(d) && s.emotion === v).length),
    }));
    Plotly.newPlot("chart", traces, { barmode: "stack", margin: { l: 50, r: 20, t: 10, b: 40 }, yaxis: { title: { text: "scenes" } },
      xaxis: { type: "category" }, legend: { orientation: "h" } }, { responsive: true, displaylogo: false });
    const names = [...new Set(page.data.map((s) => s.site || "no site"))].sort();
    const share = VALENCES.map((v) => ({
      type: "bar", orientation: "h", name: v, y: names, marker: { color: GM.COLORS[v] },
      x: names.map((n) => { const all = page.data.filter((s) => (s.site || "no site") === n); return all.length ? 100 * all.filter((s) => s.emotion === v).length / all.length : 0; }),
      hovertemplate: "%{y}: %{x:.0f}% " + v + "<extra></extra>",
    }));
    Plotly.newPlot("sites-chart", share, { barmode: "stack", margin: { l: 140, r: 20, t: 10, b: 40 }, xaxis: { title: { text: "% of scenes" }, range: [0, 100] },
      legend: { orientation: "h" } }, { responsive: true, displaylogo: false });
    const rows = $("rows"); rows.replaceChildren();
    for (const s of page.data) {
      const link = GM.el("a", { href: `/recordings/${s.recording_id}`, text: s.recording_title });
      rows.append(GM.el("tr", {}, GM.el("td", { text: GM.date(s.recorded_at) }), GM.el("td", { text: s.site || "–" }), GM.el("td", {}, link),
        GM.el("td", { text: String(s.number) }), GM.el("td", { text: `${s.start_frame}–${s.end_frame}` }),
        GM.el("td", { text: String(s.people) }), GM.el("td", {}, GM.badge(s.emotion))));
    }
  }
  for (const id of ["site", "start", "end", "emotion"]) $(id).addEventListener("change", load);
  sites().catch(() => {}).finally(load);
})();
