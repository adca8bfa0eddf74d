// The results page of `activegrasp bench report --html`: draws the leaderboard, the pair matrix and the trials
// from the JSON data in the page (no network). The state (sort, filters, opened trials) lives in the URL hash,
// e.g. index.html#sort=sr&dir=asc&outcome=drop&disagree=1&open=37, so a view of the page can be linked.
"use strict";
(function () {
  const DATA = JSON.parse(document.getElementById("site-data").textContent);
  const OUTCOMES = ["success", "drop", "fail", "invalid", "error"];
  const SVG_NS = "http://www.w3.org/2000/svg";  // a namespace name, never fetched
  const COLUMNS = [  // key, header, value for sorting, cell text
    ["rank", "#", null, null],
    ["method", "Method", (m) => m.method, (m) => m.method],
    ["trials", "Trials", (m) => m.trials, (m) => m.protocol_trials && m.protocol_trials !== m.trials ? m.trials + "/" + m.protocol_trials : String(m.trials)],
    ["success", "Success", (m) => m.success, (m) => String(m.success)],
    ["drop", "Drop", (m) => m.drop, (m) => String(m.drop)],
    ["fail", "Fail", (m) => m.fail, (m) => String(m.fail)],
    ["invalid", "Invalid", (m) => m.invalid, (m) => String(m.invalid)],
    ["error", "Error", (m) => m.error, (m) => String(m.error)],
    ["sr", "SR", (m) => m.sr, (m) => pct(m.sr)],
    ["ci", "SR 95 % CI (Wilson)", (m) => m.sr_low, (m) => m.sr === null ? "-" : pct(m.sr_low) + " \u2013 " + pct(m.sr_high)],
    ["ece", "ECE", (m) => m.ece, (m) => m.ece === null ? "-" : m.ece.toFixed(3) + " (n=" + m.ece_n + ")"],
    ["seconds", "s / trial", (m) => m.seconds, (m) => m.seconds === null ? "-" : m.seconds.toFixed(1)],
    ["host", "Host", (m) => m.host_short, (m) => m.host_short],
  ];

  function el(tag, attrs, ...children) {
    const e = document.createElement(tag);
    for (const [k, v] of Object.entries(attrs || {})) {
      if (v === null || v === undefined || v === false) continue;
      if (k === "text") e.textContent = v; else if (k === "onclick") e.addEventListener("click", v); else e.setAttribute(k, v);
    }
    for (const c of children) if (c !== null && c !== undefined) e.append(c);
    return e;
  }
  function thumb(src, alt) {  // data-loaded / data-failed say whether the file was there (the tests read them)
    const img = el("img", { src: src, alt: alt, loading: "eager", class: "thumb" });
    img.addEventListener("load", () => img.setAttribute("data-loaded", "1"));
    img.addEventListener("error", () => img.setAttribute("data-failed", "1"));
    return img;
  }
  function pct(x) { return x === null || x === undefined ? "-" : (100 * x).toFixed(1) + " %"; }
  function pts(x) { return x === null || x === undefined ? "-" : (x >= 0 ? "+" : "") + (100 * x).toFixed(1) + " pts"; }

  // ------------------------------------------------------------------------------------------------ state (URL hash)
  function readState() {
    const s = { sort: "sr", dir: "desc", outcome: "", method: "", disagree: false, open: null };
    for (const part of location.hash.replace(/^#/, "").split("&")) {
      const [k, v] = part.split("=").map(decodeURIComponent);
      if (k === "sort" && COLUMNS.some((c) => c[0] === v && c[2])) s.sort = v;
      else if (k === "dir" && (v === "asc" || v === "desc")) s.dir = v;
      else if (k === "outcome" && OUTCOMES.includes(v)) s.outcome = v;
      else if (k === "method") s.method = v;
      else if (k === "disagree") s.disagree = v === "1";
      else if (k === "open") s.open = new Set(v.split(",").filter((x) => x !== ""));
    }
    return s;
  }
  let state = readState();
  function writeState() {
    const parts = ["sort=" + state.sort, "dir=" + state.dir];
    if (state.outcome) parts.push("outcome=" + state.outcome);
    if (state.method) parts.push("method=" + encodeURIComponent(state.method));
    if (state.disagree) parts.push("disagree=1");
    if (state.open) parts.push("open=" + [...state.open].join(","));
    history.replaceState(null, "", "#" + parts.join("&"));
  }

  // ---------------------------------------------------------------------------------------------------- leaderboard
  function sortedMethods(g) {
    const col = COLUMNS.find((c) => c[0] === state.sort);
    const sign = state.dir === "asc" ? 1 : -1;
    return [...g.methods].sort((a, b) => {
      const x = col[2](a), y = col[2](b);
      if (x === y) return a.method < b.method ? -1 : 1;
      if (x === null) return 1;  // no value: last either way
      if (y === null) return -1;
      return (x < y ? -1 : 1) * sign;
    });
  }
  function leaderboard(g) {
    const table = el("table", { class: "leaderboard", "data-group": g.key });
    const head = el("tr");
    for (const [key, label, value] of COLUMNS) {
      const th = el("th", { "data-key": key, class: key === "method" || key === "host" ? "name" : null, text: label,
                            title: value ? "sort by " + label : null });
      if (value) {
        if (state.sort === key) th.setAttribute("aria-sort", state.dir === "asc" ? "ascending" : "descending");
        th.addEventListener("click", () => {
          state.dir = state.sort === key ? (state.dir === "asc" ? "desc" : "asc") : (key === "method" || key === "host" ? "asc" : "desc");
          state.sort = key;
          writeState();
          redrawLeaderboards();
        });
      }
      head.append(th);
    }
    const body = el("tbody");
    sortedMethods(g).forEach((m, i) => {
      const tr = el("tr", { "data-method": m.method });
      for (const [key, , , text] of COLUMNS) {
        const td = el("td", { class: key === "method" ? "name" : key === "host" ? "host" : key === "ci" ? "ci" : null,
                              "data-key": key, text: key === "rank" ? String(i + 1) : text(m),
                              title: key === "host" ? m.host : null });
        tr.append(td);
      }
      body.append(tr);
    });
    table.append(el("thead", {}, head), body);
    return table;
  }
  function redrawLeaderboards() {
    for (const g of DATA.groups) {
      const old = document.querySelector('table.leaderboard[data-group="' + g.key + '"]');
      old.replaceWith(leaderboard(g));
    }
  }

  // --------------------------------------------------------------------------------------------------- pair matrix
  function pairMatrix(g, mode) {  // mode "diff": SR(A) - SR(B) and p; "power": the smallest detectable difference
    const order = g.order;
    const byPair = {};
    for (const p of g.pairs) {
      byPair[p.a + "\u0000" + p.b] = { ...p, flip: false };
      byPair[p.b + "\u0000" + p.a] = { ...p, flip: true };
    }
    const table = el("table", { class: "pairs", "data-group": g.key, "data-mode": mode });
    const head = el("tr", {}, el("th", { class: "name", text: "A \\ B" }));
    order.forEach((m, j) => head.append(el("th", { title: m, text: "B" + (j + 1) })));
    table.append(head);
    order.forEach((a, i) => {
      const tr = el("tr", {}, el("th", { class: "name", text: "A" + (i + 1) + " " + a }));
      order.forEach((b) => {
        if (a === b) { tr.append(el("td", { class: "self" })); return; }
        const p = byPair[a + "\u0000" + b];
        const diff = p.diff === null ? null : (p.flip ? -p.diff : p.diff);
        const onlyA = p.flip ? p.only_b : p.only_a, onlyB = p.flip ? p.only_a : p.only_b;
        const t = Math.max(-1, Math.min(1, (diff || 0) / 0.3));
        let bg = t >= 0 ? "rgba(46,125,50," + (0.08 + 0.6 * t).toFixed(2) + ")" : "rgba(198,40,40," + (0.08 - 0.6 * t).toFixed(2) + ")";
        if (mode === "power") {  // darker: the trials resolve smaller differences
          const d = p.detectable === null ? 1 : Math.min(1, p.detectable / 0.4);
          bg = "rgba(40,70,160," + (0.08 + 0.6 * (1 - d)).toFixed(2) + ")";
        }
        const sig = p.p !== null && p.p < g.alpha;
        const td = el("td", {
          class: (sig ? "sig " : "") + (p.underpowered ? "under" : ""), style: "background:" + bg,
          title: a + " vs " + b + ": " + p.paired + " paired trials, only A succeeds " + onlyA + ", only B " + onlyB +
                 ", both " + p.both + "; SR A - B " + pts(diff) + ", exact McNemar p = " + (p.p === null ? "-" : p.p.toPrecision(3)) +
                 "; detectable difference (power " + g.power + ") " + pts(p.detectable).replace("+", "") +
                 (p.underpowered ? "; underpowered" : ""),
        }, ...(mode === "power"
          ? [p.detectable === null ? "-" : (100 * p.detectable).toFixed(0), el("br"), "d " + (p.paired ? ((onlyA + onlyB) / p.paired).toFixed(2).replace(/^0/, "") : "-")]
          : [diff === null ? "-" : (diff >= 0 ? "+" : "") + (100 * diff).toFixed(0), el("br"), p.p === null ? "-" : p.p < 0.001 ? "<.001" : p.p.toFixed(2).replace(/^0/, "")]));
        tr.append(td);
      });
      table.append(tr);
    });
    return table;
  }

  // ------------------------------------------------------------------------------------------------------- trials
  function passes(g, row) {
    if (state.disagree && !row.disagree) return false;
    if (state.outcome) {
      const runs = state.method ? [row.runs[state.method]].filter(Boolean) : Object.values(row.runs);
      if (!runs.some((r) => r.outcome === state.outcome)) return false;
    } else if (state.method && !row.runs[state.method]) return false;
    return true;
  }
  function isOpen(g, row) {
    return state.open ? state.open.has(g.key + ":" + row.trial) : Boolean(g.renders[String(row.trial)]);
  }
  function viridis(t) {
    const stops = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
    const x = Math.max(0, Math.min(1, t)) * (stops.length - 1), i = Math.min(stops.length - 2, Math.floor(x)), f = x - i;
    return "rgb(" + stops[i].map((c, k) => Math.round(c + f * (stops[i + 1][k] - c))).join(",") + ")";
  }
  function capSvg(cap, step) {
    const size = 124, pad = 8;
    const scores = step === null ? null : cap.scores[step];
    const r = Math.max(1, ...cap.xy.map(([x, y]) => Math.max(Math.abs(x), Math.abs(y))));
    const s = (size / 2 - pad) / r;
    const svg = document.createElementNS(SVG_NS, "svg");
    svg.setAttribute("width", size); svg.setAttribute("height", size); svg.setAttribute("class", "cap");
    const finite = scores ? scores.filter((v) => v !== null) : [];
    const lo = Math.min(...finite), hi = Math.max(...finite);
    cap.xy.forEach(([x, y], k) => {
      const c = document.createElementNS(SVG_NS, "circle");
      c.setAttribute("cx", (size / 2 + x * s).toFixed(1));
      c.setAttribute("cy", (size / 2 - y * s).toFixed(1));  // +y up: the cap seen from above
      let fill = "#d8d8d8", rad = 2;
      if (cap.reachable[k]) {
        rad = 3;
        if (scores && scores[k] !== null) fill = viridis(hi > lo ? (scores[k] - lo) / (hi - lo) : 0.5);
        else fill = scores ? "#fff" : "#5b8bd6";
      }
      c.setAttribute("r", rad); c.setAttribute("fill", fill);
      if (cap.reachable[k]) { c.setAttribute("stroke", "#555"); c.setAttribute("stroke-width", "0.5"); }
      if (step !== null && cap.chosen[step] === k) { c.setAttribute("stroke", "#e0007a"); c.setAttribute("stroke-width", "2"); c.setAttribute("r", 5); }
      svg.append(c);
    });
    return svg;
  }
  function runCard(g, row, method) {
    const run = row.runs[method];
    const render = (g.renders[String(row.trial)] || {})[method];
    const card = el("div", { class: "run", "data-method": method });
    card.append(el("h4", { text: method }));
    card.append(el("div", { class: "facts" },
      el("span", { class: "o-" + run.outcome, text: " " + run.outcome + " " }), " " + run.reason,
      el("br"), "p_S " + (run.p === null ? "-" : run.p.toFixed(3)) + "; views chosen " + JSON.stringify(run.views) +
      "; executed grasp " + (run.executed >= 0 ? "#" + run.executed : "none")));
    if (!render) return card;
    if (render.differences && render.differences.length) {
      const why = { other: " (the record comes from another host: another CPU or library versions)",
                    unrecorded: " (the record carries no host facts: written before they were kept, maybe by older code or models)",
                    same: " (on the host that made the record: the code or a model changed since the run)" }[render.host] || "";
      card.append(el("div", { class: "differs", text: "Re-run here differs from the record" + why + ": " +
        render.differences.join("; ") + ". The thumbnails show the re-run." }));
    } else if (render.host === "run") {
      card.append(el("div", { class: "same", text: "Drawn at run time from the recorded episode (bench run --keep-views)." }));
    } else {
      card.append(el("div", { class: "same", text: "Re-run here reproduced the record (same views, outcome and p_S)." }));
    }
    if (render.error) card.append(el("div", { class: "differs", text: "The re-run stopped: " + render.error }));
    const views = el("div", { class: "views" });
    for (const v of render.views || []) {
      views.append(el("div", { class: "view" },
        thumb(v.rgb, method + " trial " + row.trial + " " + v.label + " colour"),
        thumb(v.depth, method + " trial " + row.trial + " " + v.label + " depth"),
        v.label));
    }
    card.append(views);
    if (render.cap) {
      const caps = el("div", { class: "caps" });
      const steps = render.cap.chosen.length ? render.cap.chosen.map((_, i) => i) : [null];
      for (const i of steps) {
        const has = i !== null && render.cap.scores[i];
        caps.append(el("div", {}, capSvg(render.cap, i), el("br"),
          i === null ? "candidates (none chosen)" : "choice " + (i + 1) + (has ? ": selector scores" : ": no scores kept")));
      }
      card.append(caps);
    }
    return card;
  }
  function trialsSection(g) {
    const wrap = el("div", { class: "trials-wrap" });
    const outcomeSel = el("select", { "aria-label": "outcome filter" }, el("option", { value: "", text: "any outcome" }),
      ...OUTCOMES.map((o) => el("option", { value: o, text: o })));
    const methodSel = el("select", { "aria-label": "method filter" }, el("option", { value: "", text: "any method" }),
      ...g.order.map((m) => el("option", { value: m, text: m })));
    outcomeSel.value = state.outcome; methodSel.value = state.method;
    const dis = el("input", { type: "checkbox" }); dis.checked = state.disagree;
    const count = el("span", { class: "count" });
    const onChange = () => { state.outcome = outcomeSel.value; state.method = methodSel.value; state.disagree = dis.checked;
                             writeState(); applyFilters(); };
    for (const c of [outcomeSel, methodSel, dis]) c.addEventListener("change", onChange);
    wrap.append(el("div", { class: "controls" }, el("label", {}, "Trials where ", methodSel, " has ", outcomeSel),
      el("label", {}, dis, " methods disagree (some succeed, some do not)"), count));
    const table = el("table", { class: "trials", "data-group": g.key });
    const head = el("tr", {}, el("th", { text: "trial" }), el("th", { text: "scene" }), el("th", { class: "name", text: "target" }));
    g.order.forEach((m, j) => head.append(el("th", { title: m, text: "A" + (j + 1) })));
    table.append(el("thead", {}, head));
    const body = el("tbody");
    for (const row of g.trials) {
      const rendered = Boolean(g.renders[String(row.trial)]);
      const tr = el("tr", { class: "trial", "data-trial": row.trial, "data-disagree": row.disagree ? "1" : "0" },
        el("td", { text: String(row.trial), class: rendered ? "has-thumbs" : null, title: rendered ? "thumbnails drawn" : null }),
        el("td", { text: row.scene || "" }), el("td", { class: "name", text: row.target_name || "" }));
      for (const m of g.order) {
        const run = row.runs[m];
        tr.append(run ? el("td", { class: "o-" + run.outcome, "data-outcome": run.outcome, title: m + ": " + run.reason,
                                   text: run.outcome + (run.p === null ? "" : " " + run.p.toFixed(2)) }) : el("td", { text: "" }));
      }
      const detail = el("tr", { class: "detail", "data-trial": row.trial }, el("td", { colspan: 3 + g.order.length }));
      tr.addEventListener("click", () => {
        if (!state.open) state.open = new Set(g.trials.filter((r) => isOpen(g, r)).map((r) => g.key + ":" + r.trial));
        const k = g.key + ":" + row.trial;
        if (state.open.has(k)) state.open.delete(k); else state.open.add(k);
        writeState(); applyFilters();
      });
      body.append(tr, detail);
    }
    table.append(body);
    wrap.append(table);
    function applyFilters() {
      let shown = 0;
      for (const row of g.trials) {
        const tr = body.querySelector('tr.trial[data-trial="' + row.trial + '"]');
        const detail = body.querySelector('tr.detail[data-trial="' + row.trial + '"]');
        const ok = passes(g, row);
        shown += ok;
        tr.classList.toggle("hidden", !ok);
        const open = ok && isOpen(g, row);
        detail.classList.toggle("hidden", !open);
        const cell = detail.firstChild;
        if (open && !cell.childNodes.length) for (const m of g.order) if (row.runs[m]) cell.append(runCard(g, row, m));
      }
      count.textContent = shown + " of " + g.trials.length + " trials shown";
      outcomeSel.value = state.outcome; methodSel.value = state.method; dis.checked = state.disagree;
    }
    applyFilters();
    return wrap;
  }

  // -------------------------------------------------------------------------------------------------------- page
  function group(g) {
    const sec = el("section", { id: "g-" + g.key, class: "group", "data-group": g.key });
    sec.append(el("h2", { text: g.title }));
    sec.append(el("p", { class: "meta", text: "Renderer " + g.renderer + ", " + g.protocol_trials + " trials per method; records: " + g.files.join(", ") }));
    for (const n of g.notes) sec.append(el("div", { class: "note", text: n }));
    sec.append(el("h3", { text: "Leaderboard" }), leaderboard(g),
      el("p", { class: "legend", text: "Click a column to sort. SR over the trials that ran (errors left out), with its 95 % Wilson score interval; ECE over the executed grasps with a predicted p_S (15 bins). s / trial: mean wall-clock seconds." }));
    const hosts = el("ul", { class: "hosts" });
    for (const h of g.hosts) if (h.trim()) hosts.append(el("li", { text: h.replace(/^- /, "") }));
    sec.append(el("p", { class: "legend", text: "Hosts that produced these records (bitwise reproducible only on a host of the same key):" }), hosts);
    if (g.pairs.length) {
      const legend = {
        diff: "Cell: SR(A) - SR(B) on the paired trials in percentage points (green: A better, red: B better) and below it the exact McNemar p-value. Bold frame: p < " + g.alpha + ". Italic: underpowered (not significant, and the difference is below what these trials detect with power " + g.power + "). Hover a cell for the counts.",
        power: "Cell: the smallest SR difference, in points, that these paired trials detect (exact McNemar, alpha " + g.alpha + ", power " + g.power + ") at the pair's discordance rate d (below it: the share of trials where exactly one method succeeds). Darker: smaller differences are resolved. Italic: underpowered.",
      };
      const modeSel = el("select", { "aria-label": "pair matrix" }, el("option", { value: "diff", text: "SR difference and p" }),
        el("option", { value: "power", text: "power: smallest detectable difference" }));
      const note = el("p", { class: "legend", text: legend.diff });
      let matrix = pairMatrix(g, "diff");
      modeSel.addEventListener("change", () => {
        const next = pairMatrix(g, modeSel.value);
        matrix.replaceWith(next); matrix = next; note.textContent = legend[modeSel.value];
      });
      sec.append(el("h3", { text: "Paired comparisons (exact McNemar on the trials both ran)" }),
        el("div", { class: "controls" }, el("label", {}, "Show ", modeSel)), matrix, note);
    }
    if (Object.keys(g.plots).length) {
      const plots = el("div", { class: "plots" });
      for (const kind of ["sr", "reliability", "times"]) if (g.plots[kind]) plots.append(el("img", { src: g.plots[kind], alt: g.protocol + " " + kind + " plot" }));
      sec.append(el("h3", { text: "Plots" }), plots);
    }
    sec.append(el("h3", { text: "Trials" }),
      el("p", { class: "legend", text: "A1, A2, ... are the leaderboard's methods in the pair matrix's order. Click a trial for every method's outcome, reason and p_S; trials marked \u25A3 also show the views each method took (colour and depth, the target outlined in magenta), the candidate cap seen from above (colour: the selector's scores at each choice, yellow highest; the ringed candidate was chosen; grey: unreachable) and the executed grasp drawn into the last view (yellow)." }),
      trialsSection(g));
    return sec;
  }

  document.getElementById("meta").textContent = "Generated " + DATA.generated + " by " + DATA.command;
  for (const w of DATA.warnings) document.getElementById("warnings").append(el("div", { class: "warning", text: w }));
  const nav = document.getElementById("groups-nav");
  if (DATA.groups.length > 1) for (const g of DATA.groups) nav.append(el("a", { href: "#g-" + g.key, text: g.title }));
  const main = document.getElementById("groups");
  for (const g of DATA.groups) main.append(group(g));
  document.body.setAttribute("data-ready", "1");
})();
