// History: scene emotions across recordings and days, per site. Each recording counts once, with its
// latest analysis (GET /api/v1/history says which methods and models every aggregate counts).
"use strict";
(() => {
  const $ = (x) => document.getElementById(x);
  const EMOTIONS = ["positive", "neutral", "negative", "none"];
  const NAME = { positive: "positive", neutral: "neutral", negative: "negative", none: "no face" };
  const FILTERS = ["site", "start", "end", "emotion", "method", "model", "excluded"];

  function methodText(m) { return `${m.method} · ${m.model || "model not recorded"}`; }
  function plural(n, word) { return `${n} ${word}${n === 1 ? "" : "s"}`; }
  function methodsText(list) {
    return list.map((m) => `${methodText(m)} (${plural(m.scenes, "scene")} of ${plural(m.recordings, "recording")})`).join("; ");
  }
  // a whole-number axis step: 1, 2, 5, 10, 20, 50... so that no tick falls between two scenes
  function integerStep(max) {
    for (const step of [1, 2, 5, 10, 20, 50, 100, 200, 500, 1000, 2000, 5000]) if (max / step <= 8) return step;
    return Math.ceil(max / 8);
  }
  function query() {
    const q = new URLSearchParams();
    for (const k of ["site", "emotion", "method", "model"]) if ($(k).value) q.set(k, $(k).value);
    if ($("start").value) q.set("start", `${$("start").value}T00:00:00`);
    if ($("end").value) q.set("end", `${$("end").value}T23:59:59`);
    if ($("excluded").checked) q.set("excluded", "true");
    return q;
  }
  function fillChoices(select, values, all) {
    const keep = select.value;
    select.replaceChildren(GM.el("option", { value: "", text: all }));
    for (const v of values) select.append(GM.el("option", { value: v, text: v || "model not recorded" }));
    select.value = values.includes(keep) ? keep : "";
  }
  async function sites() {
    const page = await GM.api("/api/v1/recordings?limit=500");
    for (const s of [...new Set(page.data.map((r) => r.site).filter(Boolean))].sort()) $("site").append(GM.el("option", { value: s, text: s }));
  }

  function describe(h) {
    const parts = [h.scenes ? `Counting ${plural(h.scenes, "scene")} of ${plural(h.recordings, "recording")}` : "Nothing to count"];
    if (h.methods.length === 1) parts[0] += `, read with method ${methodText(h.methods[0])}`;
    parts[0] += ".";
    parts.push("Each recording counts once, with its latest analysis" +
      (h.reanalysed ? ` (${plural(h.reanalysed, "recording")} analysed more than once: only the latest analysis counts).` : "."));
    if (h.excluded) parts.push(`${plural(h.excluded, "excluded recording")} left out (tick “also excluded recordings” to count them).`);
    $("counted-text").textContent = parts.join(" ");
    const mixed = h.methods.length > 1;
    $("mixed-methods").hidden = !mixed;
    if (mixed) $("mixed-methods").textContent = `These aggregates mix ${h.methods.length} methods or models: ${methodsText(h.methods)}. ` +
      "Pick one under Method and Emotion model to compare like with like.";
    const what = h.methods.length ? `Counts scenes read with ${methodsText(h.methods)}.` : "";
    $("days-what").textContent = what;
    $("sites-what").textContent = `${what} Each bar is 100% of the site's scenes; the numbers are the scenes themselves. ` +
      "Under each share, its 95% interval counting each scene once; “Frames with a face” counts each frame once, its interval each person once.";
  }

  function drawDays(h) {
    const x = h.days.map((d) => d.day);
    const traces = EMOTIONS.map((e) => ({
      type: "bar", name: NAME[e], x, y: h.days.map((d) => d.counts[e]), marker: { color: GM.COLORS[e] },
      customdata: h.days.map((d) => [d.percent[e], d.scenes, d.methods.map(methodText).join(", "), ...d.interval[e]]),
      hovertemplate: `%{x}: %{y} ${NAME[e]} scenes of %{customdata[1]} (%{customdata[0]:.0f}%, 95% interval %{customdata[3]:.0f}–%{customdata[4]:.0f}%)` +
        "<br>%{customdata[2]}<extra></extra>",
    }));
    const top = Math.max(1, ...h.days.map((d) => d.scenes));
    Plotly.newPlot("chart", traces, {
      barmode: "stack", margin: { l: 50, r: 20, t: 10, b: 40 }, legend: { orientation: "h", traceorder: "normal" },
      yaxis: { title: { text: "scenes" }, tick0: 0, dtick: integerStep(top), tickformat: "d", rangemode: "tozero" },
      xaxis: { type: "category" },
    }, { responsive: true, displaylogo: false });
  }

  function siteName(s) { return s.site || "no site"; }
  function drawSites(h) {
    const names = h.sites.map((s) => `${siteName(s)} (${plural(s.scenes, "scene")})`);
    const share = EMOTIONS.map((e) => ({
      type: "bar", orientation: "h", name: NAME[e], y: names, marker: { color: GM.COLORS[e] },
      x: h.sites.map((s) => s.percent[e]),
      text: h.sites.map((s) => (s.counts[e] ? `${Math.round(s.percent[e])}% (${s.counts[e]})` : "")),
      textposition: "inside", insidetextanchor: "middle",
      customdata: h.sites.map((s) => [s.counts[e], s.scenes, ...s.interval[e]]),
      hovertemplate: `%{y}: %{x:.0f}% ${NAME[e]} — %{customdata[0]} of %{customdata[1]} scenes` +
        "<br>95% interval over scenes: %{customdata[2]:.0f}–%{customdata[3]:.0f}%<extra></extra>",
    }));
    Plotly.newPlot("sites-chart", share, {
      barmode: "stack", margin: { l: 180, r: 20, t: 10, b: 40 }, legend: { orientation: "h", traceorder: "normal" },
      yaxis: { autorange: "reversed" }, xaxis: { title: { text: "% of the site's scenes" }, range: [0, 100] },
      height: Math.max(180, 90 + 46 * h.sites.length),
    }, { responsive: true, displaylogo: false });
    const rows = $("site-rows"); rows.replaceChildren();
    for (const s of h.sites) {
      const cells = EMOTIONS.map((e) => GM.el("td", { text: `${Math.round(s.percent[e])}% (${s.counts[e]})` },
        GM.el("div", { class: "help interval", text: `${Math.round(s.interval[e][0])}–${Math.round(s.interval[e][1])}%` })));
      rows.append(GM.el("tr", { "data-site": siteName(s) }, siteCell(s), GM.el("td", { text: String(s.scenes) }),
        GM.el("td", { text: String(s.recordings) }), ...cells, framesCell(s.shares), GM.el("td", { text: s.methods.map(methodText).join("; ") })));
    }
  }

  function siteCell(s) {  // the site, and its label page (teach the reader its faces)
    if (!s.site) return GM.el("td", { text: siteName(s) });
    return GM.el("td", {}, s.site, GM.el("div", { class: "help" },
      GM.el("a", { class: "label-site", href: `/sites/${encodeURIComponent(s.site)}/label`, text: "label its faces" })));
  }

  // a group's frames with a face, all its scenes together, and the interval over its people
  function framesCell(shares) {
    const td = GM.el("td", {}, GM.mood(shares.predominant, shares));
    const i = shares.interval;
    if (i && shares.predominant) {
      const [low, high] = i[shares.predominant];
      td.append(GM.el("div", { class: "help interval", text: `${shares.predominant}: 95% interval over ${i.n === 1 ? "1 person" : `${i.n} people`} ${Math.round(low)}–${Math.round(high)}%` }));
    }
    return td;
  }

  function drawTable(page) {
    const rows = $("rows"); rows.replaceChildren();
    for (const s of page.data) {
      const link = GM.el("a", { href: `/recordings/${s.recording_id}`, text: s.recording_title });
      const what = GM.el("td", { text: methodText(s) });
      if (s.analyses > 1) what.append(GM.el("div", { class: "help", text: `latest of ${s.analyses} analyses` }));
      const recording = GM.el("td", {}, link);
      if (s.excluded) recording.append(GM.el("div", { class: "help", text: "excluded from history" }));
      rows.append(GM.el("tr", { "data-recording": String(s.recording_id) }, GM.el("td", { text: GM.date(s.recorded_at) }),
        GM.el("td", { text: s.site || "–" }), recording, what,
        GM.el("td", { text: String(s.number) }), GM.el("td", { text: `${s.start_frame}–${s.end_frame}` }),
        GM.el("td", { text: String(s.people) }), GM.el("td", {}, GM.mood(s.emotion, s.shares, { low: s.low_confidence }))));
    }
    if (page.count > page.data.length) {
      rows.append(GM.el("tr", {}, GM.el("td", { colspan: "8", class: "help", text: `The first ${page.data.length} of ${page.count} scenes; the CSV has them all.` })));
    }
  }

  function siteReport() {  // the chosen site's report for the chosen dates (app/report/)
    const link = $("site-report"), site = $("site").value;
    link.hidden = !site;
    const q = new URLSearchParams({ site });
    if ($("start").value) q.set("start", $("start").value);
    if ($("end").value) q.set("end", $("end").value);
    link.href = `/reports/site?${q}`;
  }

  async function load() {
    const q = query();
    let h, page;
    try {
      [h, page] = await Promise.all([GM.api(`/api/v1/history?${q}`), GM.api(`/api/v1/scenes?${q}&limit=5000`)]);
      $("error").hidden = true;
    } catch (err) { $("error").hidden = false; $("error").textContent = `Could not load scenes: ${err.message}`; return; }
    fillChoices($("method"), [...new Set(h.available.map((m) => m.method))].sort(), "all methods");
    fillChoices($("model"), [...new Set(h.available.filter((m) => !$("method").value || m.method === $("method").value).map((m) => m.model))].sort(), "all models");
    $("csv").href = `/api/v1/history/scenes.csv?${q}`;
    siteReport();
    const empty = h.scenes === 0;
    $("empty").hidden = !empty; $("chart-section").hidden = empty; $("table-section").hidden = empty; $("counted").hidden = empty && !h.excluded;
    describe(h);
    if (!empty) { drawDays(h); drawSites(h); drawTable(page); }
    document.body.dataset.loaded = q.toString();
  }
  for (const id of FILTERS) $(id).addEventListener("change", load);
  sites().catch(() => {}).finally(load);
})();
