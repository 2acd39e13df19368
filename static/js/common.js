// Shared helpers: the API client, formatting, badges. In token mode the browser is logged in by
// an HttpOnly session cookie (/login), sent with every request; scripts never see the token.
"use strict";
const GM = (() => {
  localStorage.removeItem("groupmood-token");  // older versions kept the token here

  function toLogin() {
    location.assign(`/login?next=${encodeURIComponent(location.pathname + location.search)}`);
  }

  async function api(path, options = {}) {
    const response = await fetch(path, Object.assign({ credentials: "same-origin" }, options));
    if (response.status === 401) toLogin();
    if (!response.ok) {
      let detail = `${response.status} ${response.statusText}`;
      try { detail = (await response.json()).detail || detail; } catch (e) { /* not JSON */ }
      const error = new Error(detail); error.status = response.status; throw error;
    }
    return response.status === 204 ? null : response.json();
  }

  const LABEL = { positive: "positive", neutral: "neutral", negative: "negative" };
  function badge(emotion) {
    const span = document.createElement("span");
    span.className = `badge ${emotion || "none"}`;
    span.textContent = emotion ? LABEL[emotion] : "no face";
    return span;
  }
  // A span's emotion told whole (scene, recording, person): its label, or "mixed" when no valence
  // clearly leads (app/pipeline/shares.py), a bar of its valence shares and the percentages
  // beside it; the counts and the 7-label shares in the tooltip. Without shares: the label alone.
  const VALENCES = ["positive", "neutral", "negative"];
  function mood(emotion, shares, extra = {}) {
    const box = el("span", { class: "mood" });
    if (!shares || !shares.with_face) { box.append(badge(emotion)); return box; }
    const label = shares.mixed ? el("span", { class: "badge mixed", text: "mixed" }) : badge(emotion);
    const bar = el("span", { class: "mix", "aria-hidden": "true" });
    for (const v of VALENCES) { const part = el("span", { class: v }); part.style.width = `${shares.percent[v]}%`; bar.append(part); }
    const pct = VALENCES.map((v) => `${Math.round(shares.percent[v])}% ${v}`).join(" · ");
    box.append(label, bar);
    if (!extra.compact) box.append(el("span", { class: "pct", text: pct }));
    if (extra.low) box.append(el("span", { class: "low", text: "low confidence" }));
    const labels = Object.entries(shares.label_percent || {}).filter(([, p]) => p > 0).sort((a, b) => b[1] - a[1])
      .map(([l, p]) => `${l} ${Math.round(p)}%`).join(", ");
    box.title = `${VALENCES.map((v) => `${shares.counts[v]} ${v}`).join(", ")} of ${shares.with_face} frames with a face` +
      (shares.mixed ? ` — mixed: no valence has a clear majority (${emotion || "none"} leads)` : "") + (labels ? `\nfaces: ${labels}` : "");
    box.dataset.mixed = String(shares.mixed);
    box.setAttribute("aria-label", `${shares.mixed ? "mixed" : emotion}: ${pct}`);
    return box;
  }
  function duration(seconds) {
    if (seconds == null) return "–";
    const m = Math.floor(seconds / 60), s = Math.round(seconds % 60);
    return m ? `${m} min ${s} s` : `${s} s`;
  }
  function date(iso) { return new Date(iso + (iso.endsWith("Z") ? "" : "Z")).toLocaleString(); }
  function el(tag, attrs = {}, ...children) {
    const node = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs)) {
      if (k === "class") node.className = v; else if (k === "text") node.textContent = v; else node.setAttribute(k, v);
    }
    for (const c of children) node.append(c);
    return node;
  }
  // the palette is app.css's (its :root custom properties): one place for badges, charts and reports
  const css = getComputedStyle(document.documentElement);
  const paint = (name) => css.getPropertyValue(name).trim();
  const COLORS = { positive: paint("--positive"), neutral: paint("--neutral"), negative: paint("--negative"), none: paint("--noface") };
  const EMOTIONS = ["angry", "disgust", "fear", "happy", "sad", "surprise", "neutral"];
  const VALENCE_OF = { happy: "positive", surprise: "neutral", neutral: "neutral", sad: "negative",
                       fear: "negative", disgust: "negative", angry: "negative" };
  // a staff label as given (an emotion or a valence), coloured by its valence
  function labelBadge(label, text = label) {
    const span = badge(VALENCE_OF[label] || label);
    span.textContent = text;
    return span;
  }
  const EMOTION_COLORS = Object.fromEntries(EMOTIONS.map((e) => [e, paint(`--e-${e}`)]));
  // plotly.js (4.8 MB) loads after the page has painted its facts: charts call GM.plotly().then(...)
  let plotlyLoading = null;
  function plotly() {
    if (window.Plotly) return Promise.resolve(window.Plotly);
    if (!plotlyLoading) {
      plotlyLoading = new Promise((resolve, reject) => {
        const script = document.createElement("script");
        script.src = "/vendor/plotly.min.js"; script.async = true;
        script.onload = () => resolve(window.Plotly);
        script.onerror = () => { plotlyLoading = null; reject(new Error("could not load the chart library (/vendor/plotly.min.js)")); };
        document.head.append(script);
      });
    }
    return plotlyLoading;
  }
  function wsUrl(path) {
    const url = new URL(path, location.href);
    url.protocol = location.protocol === "https:" ? "wss:" : "ws:";
    return url.toString();
  }
  return { api, badge, labelBadge, mood, duration, date, el, COLORS, EMOTIONS, EMOTION_COLORS, VALENCE_OF, plotly, toLogin, wsUrl };
})();
