// The game viewer of report.html: plain DOM, no library. State lives in the URL hash
// (#trial=...&compare=...&split=...&point=K), read at load, so a link opens one view;
// &only=games hides the rest of the report.
(function () {
  "use strict";
  const data = JSON.parse(document.getElementById("viewer-data").textContent);
  const root = document.getElementById("viewer");
  const status = document.getElementById("status");
  const names = Object.keys(data.trials);
  const SPLITS = ["seen", "unseen_instance", "unseen_class"];
  const TITLES = data.split_titles || {};
  const word = (s) => TITLES[s] || s.replace(/_/g, " ");  // "unseen class", not unseen_class
  const state = { trial: names[0], compare: "", split: "seen", point: -1, only: "" };

  function el(tag, attrs, kids) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (k === "text") e.textContent = v; else e.setAttribute(k, v);
    }
    for (const kid of kids || []) e.appendChild(kid);
    return e;
  }
  const png = (i, cls) => (i === null || i === undefined
    ? el("span", { class: "noimg", text: "?" })  // not recorded (no iteration 0 row)
    : el("img", cls ? { src: "data:image/png;base64," + data.images[i], class: cls }
      : { src: "data:image/png;base64," + data.images[i] }));
  // Canvases and sketches are stored white strokes on black (docs/layout.md); the CSS class
  // "drawing" shows them as the paper does, black on white, like the evolution grids.

  function readHash() {
    const p = new URLSearchParams(location.hash.slice(1));
    if (data.trials[p.get("trial")]) state.trial = p.get("trial");
    const c = p.get("compare");
    state.compare = data.trials[c] && c !== state.trial ? c : "";
    if (SPLITS.includes(p.get("split"))) state.split = p.get("split");
    state.only = p.get("only") === "games" ? "games" : "";
    const k = parseInt(p.get("point"), 10);
    const n = data.trials[state.trial].points.length;
    state.point = Number.isNaN(k) ? n - 1 : Math.max(0, Math.min(n - 1, k));
  }
  function writeHash() {
    const p = new URLSearchParams({ trial: state.trial, split: state.split, point: state.point });
    if (state.compare) p.set("compare", state.compare);
    if (state.only) p.set("only", state.only);
    history.replaceState(null, "", "#" + p.toString());
  }

  function select(id, options, value, onchange) {
    const s = el("select", { id: id });
    for (const [v, text] of options) {
      const o = el("option", { value: v, text: text });
      if (v === value) o.selected = true;
      s.appendChild(o);
    }
    s.addEventListener("change", () => { onchange(s.value); writeHash(); render(); });
    return s;
  }

  function controls() {
    const t = data.trials[state.trial];
    const opts = names.map((n) => [n, data.trials[n].label + " (" + n + ")"]);
    const slider = el("input", { id: "point", type: "range", min: 0, max: t.points.length - 1,
                                 value: state.point, step: 1 });
    const shown = el("span", { id: "point-label", text: "iteration " + t.points[state.point] });
    slider.addEventListener("input", () => {
      state.point = parseInt(slider.value, 10);
      shown.textContent = "iteration " + t.points[state.point];
      writeHash(); renderPanels();
    });
    return el("div", { id: "controls" }, [
      el("label", { text: "trial " }, [select("trial", opts, state.trial, (v) => {
        state.trial = v; state.point = data.trials[v].points.length - 1;
        if (state.compare === v) state.compare = "";
      })]),
      el("label", { text: "compare with " }, [select("compare", [["", "none"], ...opts],
        state.compare, (v) => { state.compare = v === state.trial ? "" : v; })]),
      el("label", { text: "split " }, [select("split", SPLITS.map((s) => [s, word(s)]), state.split,
        (v) => { state.split = v; })]),
      el("label", { text: "evaluation point " }, [slider]), shown,
    ]);
  }

  function nearest(points, it) {  // the point of another trial closest to iteration it
    return points.reduce((a, b) => (Math.abs(b - it) < Math.abs(a - it) ? b : a));
  }

  function step(g, k) {
    const final = k === g.step - 1;
    const probs = g.probs[k];
    const m = probs.length - 1;
    const opts = g.context_classes.map((name, j) => {
      let cls = "opt" + (j === g.target ? " target" : "");
      if (final && j === g.choice) cls += " chosen " + (g.correct ? "right" : "wrong");
      const box = el("div", { class: "barbox" }, [
        el("div", { class: "bar", style: "height:" + (100 * probs[j]).toFixed(1) + "%" })]);
      const im = png(g.context[j]); im.title = name + (j === g.target ? " (target)" : "");
      return el("div", { class: cls, title: "p = " + probs[j].toFixed(3) }, [im, box]);
    });
    let wcls = "opt wait";
    if (final && g.choice === m) wcls += " chosen wrong";
    const wbox = el("div", { class: "barbox" }, [
      el("div", { class: "bar", style: "height:" + (100 * probs[m]).toFixed(1) + "%" })]);
    opts.push(el("div", { class: wcls, title: "p(wait) = " + probs[m].toFixed(3) },
      [el("div", { class: "wait-label", text: "wait" }), wbox]));
    const canvas = png(g.canvases[k], "canvas drawing");
    return el("div", { class: "step" + (final ? " final" : "") }, [
      canvas, el("div", { text: "step " + (k + 1) }), el("div", { class: "ctx" }, opts)]);
  }

  function game(g) {
    const verdict = g.choice === g.context_classes.length ? "waited to the end: failed"
      : "chose " + g.context_classes[g.choice] + " at step " + g.step +
        (g.correct ? ": right" : ": wrong");
    const head = el("div", { class: "game-head" }, [png(g.image), png(g.sketch, "drawing"),
      el("span", { text: g.cls + " (game " + g.game + "): " }),
      el("span", { class: g.correct ? "right" : "wrong", text: verdict })]);
    return el("div", { class: "game", "data-game": g.game }, [
      head, el("div", { class: "strip" }, g.canvases.map((_, k) => step(g, k)))]);
  }

  function panel(name, it) {
    const t = data.trials[name];
    const games = (t.splits[state.split] || {})[String(it)] || [];
    const right = games.filter((g) => g.correct).length;
    return el("div", { class: "panel", "data-trial": name, "data-iteration": it }, [
      el("h3", { text: t.label + ", iteration " + it }),
      el("p", { class: "note", text: games.length + " games of " + word(state.split) + ", " +
        right + " right" }), ...games.map(game)]);
  }

  function renderPanels() {
    const old = document.getElementById("panels");
    if (old) old.remove();
    const it = data.trials[state.trial].points[state.point];
    const panels = [panel(state.trial, it)];
    if (state.compare) panels.push(panel(state.compare, nearest(data.trials[state.compare].points, it)));
    root.appendChild(el("div", { id: "panels", class: "panels" }, panels));
    report();
  }

  function render() {
    root.textContent = "";
    root.appendChild(controls());
    renderPanels();
  }

  let generation = 0;
  function report() {  // how many images decoded, for a reader and for the browser test
    const mine = ++generation;
    const imgs = Array.from(document.images);
    const settle = (i) => (i.complete ? Promise.resolve() : new Promise((done) => {
      i.addEventListener("load", done, { once: true });
      i.addEventListener("error", done, { once: true });
    }));
    Promise.all(imgs.map(settle)).then(() => {
      if (mine !== generation) return;
      const ok = imgs.filter((i) => i.complete && i.naturalWidth > 0 && i.naturalHeight > 0);
      const first = document.querySelector("#panels .panel");
      const shown = first ? first.querySelectorAll(".game").length : 0;
      status.dataset.images = imgs.length;
      status.dataset.decoded = ok.length;
      status.dataset.games = shown;
      status.dataset.iteration = first ? first.dataset.iteration : "";
      status.textContent = ok.length + " of " + imgs.length + " images decoded; " + shown +
        " games shown";
    });
  }

  if (!names.length) { report(); return; }
  const linked = location.hash.includes("trial=");
  readHash();
  render();
  const report_ = document.getElementById("report");
  report_.hidden = !!state.only;
  if (!state.only && linked) document.getElementById("games").scrollIntoView();
  window.addEventListener("hashchange", () => {
    readHash(); render(); report_.hidden = !!state.only;
  });
})();
