// The people of a recording on its timeline page: one lane per person (a face track) under the
// timeline, following its zoom, a lane marking the scenes read with low confidence, and the people
// of each scene on its card. Face crops come from the server, blurred when it blurs faces.
"use strict";
const GMPeople = (() => {
  const el = (...a) => GM.el(...a);

  function face(person, size) {
    const url = person.key_face && person.key_face.url;
    if (url) return el("img", { class: `face ${size}`, src: url, alt: `Person ${person.track}'s face`, loading: "lazy" });
    return el("span", { class: `face ${size} noface`, text: String(person.track), "aria-hidden": "true" });
  }
  function when(p) {
    return p.start_s != null && p.end_s != null ? `${p.start_s.toFixed(1)}–${p.end_s.toFixed(1)} s` : `frames ${p.first_frame}–${p.last_frame}`;
  }

  // a bar over [first, last] within the window [start, end] (frames, inclusive); null when outside it
  function place(bar, first, last, start, end) {
    const span = end - start + 1;
    const a = Math.max(first, start), b = Math.min(last, end);
    if (b < a) { bar.hidden = true; return; }
    bar.hidden = false;
    bar.style.left = `${100 * (a - start) / span}%`;
    bar.style.width = `${Math.max(0.3, 100 * (b - a + 1) / span)}%`;
  }

  function spanBar(cls, first, last, title) {
    const bar = el("span", { class: `lane-bar ${cls}`, title });
    bar.dataset.first = String(first); bar.dataset.last = String(last);
    return bar;
  }

  // lanes: one for the low-confidence scenes, one per person; `plot` is the timeline whose
  // data-view ("start-end") they follow
  function lanes(box, people, scenes, total, plot) {
    const rows = box.querySelector(".lane-rows"); rows.replaceChildren();
    const low = scenes.filter((s) => s.low_confidence);
    const bars = [];
    const lowTrack = el("div", { class: "lane-track" });
    for (const s of low) {
      const bar = spanBar("low", s.start_frame, s.end_frame, `Scene ${s.number}: read with low confidence (${Math.round(100 * (s.confidence || 0))}%)`);
      lowTrack.append(bar); bars.push(bar);
    }
    rows.append(el("div", { class: "lane", "data-lane": "low-confidence" },
      el("div", { class: "lane-label" }, el("strong", { text: "Low confidence" }),
        el("span", { class: "help", text: low.length ? `${low.length} scene${low.length === 1 ? "" : "s"}` : "none" })), lowTrack));
    for (const p of people) {
      const track = el("div", { class: "lane-track" });
      // their span, in the colour of their predominant valence (dashed: mixed); zoomed in to a few
      // hundred frames, each frame they are seen in is drawn over it in its own colour (detail())
      const bar = spanBar(`${p.emotion || "none"}${p.mixed ? " mixed" : ""}`, p.first_frame, p.last_frame,
        `Person ${p.track}, ${when(p)}: ${p.mixed ? `mixed (${p.emotion} leads)` : p.emotion || "no emotion"}`);
      const canvas = el("canvas", { class: "lane-frames", "aria-hidden": "true" });
      canvas.dataset.track = String(p.track);
      track.append(bar, canvas); bars.push(bar);
      rows.append(el("div", { class: "lane", "data-lane": `person-${p.track}` },
        el("div", { class: "lane-label" }, face(p, "small"), el("strong", { text: `Person ${p.track}` }),
          GM.mood(p.emotion, p.shares)), track));
    }
    box.hidden = false;
    box.querySelector(".lane-count").textContent = people.length ? `${people.length} ${people.length === 1 ? "person" : "people"}` : "no person tracked (the paper's method does not track faces)";
    const follow = () => {
      const margin = (plot._fullLayout && plot._fullLayout.margin) || { l: 70, r: 20 };  // align with the plot's frame axis
      box.style.setProperty("--lane-left", `${margin.l}px`); box.style.setProperty("--lane-right", `${margin.r}px`);
      const [start, end] = (plot.dataset.view || `1-${total}`).split("-").map(Number);
      for (const bar of bars) place(bar, Number(bar.dataset.first), Number(bar.dataset.last), start, end);
      const last = detail.last;  // drawn before the lanes had a width (the chart library still loading)?
      if (last && last.box === box && last.start === start && last.end === end) paint(box, last.frames, start, end);
      for (const c of box.querySelectorAll("canvas.lane-frames")) c.hidden = c.dataset.view !== `${start}-${end}`;
    };
    follow();
    if (lanes.observer) lanes.observer.disconnect();
    lanes.observer = new MutationObserver(follow);
    lanes.observer.observe(plot, { attributes: true, attributeFilter: ["data-view"] });
  }

  // each person's own frames in the window [start, end], from frames with their faces (the
  // /frames answer): a column a frame, in the colour of the person's face valence in it
  function detail(box, frames, start, end) {
    detail.last = { box, frames, start, end };
    paint(box, frames, start, end);
  }
  function paint(box, frames, start, end) {
    const span = end - start + 1;
    const colours = getComputedStyle(document.documentElement);
    for (const c of box.querySelectorAll("canvas.lane-frames")) {
      const track = Number(c.dataset.track);
      const w = c.clientWidth || c.parentElement.clientWidth, h = c.clientHeight || 14;
      if (!w) { delete c.dataset.view; continue; }  // not laid out yet: follow() paints it once it is
      c.width = Math.round(w * devicePixelRatio); c.height = Math.round(h * devicePixelRatio);
      const g = c.getContext("2d"); g.clearRect(0, 0, c.width, c.height);
      const col = c.width / span;
      for (const f of frames) {
        const face = (f.faces || []).find((x) => x.track === track);
        if (!face || f.number < start || f.number > end) continue;
        g.fillStyle = colours.getPropertyValue(`--${face.valence}`).trim() || "#888";
        g.fillRect(Math.floor((f.number - start) * col), 0, Math.ceil(col), c.height);
      }
      c.dataset.view = `${start}-${end}`; c.hidden = false;
    }
  }

  // the people seen in scene `number`, for its card
  function ofScene(people, number) {
    const seen = people.filter((p) => p.scenes.includes(number));
    const box = el("div", { class: "card-people" });
    if (!seen.length) return box;
    for (const p of seen) {
      box.append(el("span", { class: "person", title: `Person ${p.track}, ${when(p)}`, "data-track": String(p.track) },
        face(p, "tiny"), GM.mood(p.emotion, p.shares, { compact: true })));
    }
    return box;
  }
  return { lanes, detail, ofScene };
})();
