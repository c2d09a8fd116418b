(function () {
  "use strict";
  var D = JSON.parse(document.getElementById("skd-data").textContent);

  // ------------------------------------------------------------------ sortable tables
  function cellKey(row, i, numeric) {
    var text = row.cells[i] ? row.cells[i].textContent.trim() : "";
    if (!numeric) return text;
    if (text === "∞") return Infinity;
    var v = parseFloat(text.replace(/\u202f/g, ""));
    return isNaN(v) ? Infinity : v;
  }
  function compare(a, b) {
    if (a === b) return 0;
    return a < b ? -1 : 1;
  }
  Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), function (table) {
    var heads = table.tHead ? table.tHead.rows[0].cells : [];
    Array.prototype.forEach.call(heads, function (th, i) {
      th.tabIndex = 0;
      th.title = "sort by " + th.textContent;
      function sort() {
        var numeric = th.getAttribute("data-t") === "n";
        var dir = th.getAttribute("aria-sort") === "ascending" ? -1 : 1;
        Array.prototype.forEach.call(heads, function (h) { h.removeAttribute("aria-sort"); });
        th.setAttribute("aria-sort", dir > 0 ? "ascending" : "descending");
        var body = table.tBodies[0];
        var keyed = Array.prototype.map.call(body.rows, function (r, k) { return [cellKey(r, i, numeric), k, r]; });
        keyed.sort(function (a, b) {
          var c = numeric ? compare(a[0], b[0]) : a[0].localeCompare(b[0], undefined, { numeric: true });
          return c * dir || a[1] - b[1];
        });
        var frag = document.createDocumentFragment();
        keyed.forEach(function (k) { frag.appendChild(k[2]); });
        body.appendChild(frag);
        if (table.skdPager) table.skdPager.reset();
      }
      th.addEventListener("click", sort);
      th.addEventListener("keydown", function (e) { if (e.key === "Enter" || e.key === " ") { e.preventDefault(); sort(); } });
    });
  });

  // ------------------------------------------------------------------ long tables: one page at a time
  // Every row is in the page (without JavaScript all show); the pager hides all but one page of the rows
  // that match the filter, so a city's tables stay a screen or two tall.
  function makePager(table) {
    var body = table.tBodies[0], size = parseInt(table.getAttribute("data-page") || "50", 10), page = 0, query = "", shown = [];
    if (!body || body.rows.length <= size) return;
    var bar = document.createElement("div");
    bar.className = "pager";
    function button(text, title) {
      var b = document.createElement("button");
      b.type = "button"; b.textContent = text; b.title = title;
      bar.appendChild(b);
      return b;
    }
    var filter = document.createElement("input");
    filter.type = "search"; filter.placeholder = "filter rows"; filter.setAttribute("aria-label", "filter the rows of this table");
    bar.appendChild(filter);
    var first = button("«", "first page"), prev = button("‹", "previous page");
    var info = document.createElement("span");
    info.className = "info";
    bar.appendChild(info);
    var next = button("›", "next page"), last = button("»", "last page");
    var per = document.createElement("select");
    per.setAttribute("aria-label", "rows per page");
    [size, 100, 500].filter(function (n, i, a) { return a.indexOf(n) === i; }).forEach(function (n) {
      var o = document.createElement("option");
      o.value = String(n); o.textContent = n + " per page";
      per.appendChild(o);
    });
    bar.appendChild(per);
    var wrap = table.closest(".tablewrap") || table;
    wrap.parentNode.insertBefore(bar, wrap);
    function pages() { return Math.max(1, Math.ceil(shown.length / size)); }
    function show() {
      var rows = body.rows, q = query;
      shown = [];
      for (var i = 0; i < rows.length; i++) {
        if (!q || rows[i].textContent.toLowerCase().indexOf(q) >= 0) shown.push(rows[i]);
        rows[i].hidden = true;
      }
      page = Math.min(page, pages() - 1);
      var a = page * size, b = Math.min(shown.length, a + size);
      for (var j = a; j < b; j++) shown[j].hidden = false;
      info.textContent = (shown.length ? "rows " + (a + 1) + "–" + b + " of " + shown.length : "no rows") +
        (q ? " matching (" + rows.length + " in all)" : "") + " · page " + (page + 1) + " of " + pages();
      first.disabled = prev.disabled = page === 0;
      next.disabled = last.disabled = page >= pages() - 1;
    }
    function go(p) { page = Math.max(0, Math.min(p, pages() - 1)); show(); }
    first.addEventListener("click", function () { go(0); });
    prev.addEventListener("click", function () { go(page - 1); });
    next.addEventListener("click", function () { go(page + 1); });
    last.addEventListener("click", function () { go(pages() - 1); });
    per.addEventListener("change", function () { size = parseInt(per.value, 10); go(0); });
    filter.addEventListener("input", function () { query = filter.value.trim().toLowerCase(); page = 0; show(); });
    table.skdPager = {
      reset: function () { go(0); },
      reveal: function (row) { var i = shown.indexOf(row); if (i >= 0) go(Math.floor(i / size)); },
      rows: function () { return shown; }
    };
    show();
  }
  Array.prototype.forEach.call(document.querySelectorAll("table.sortable"), makePager);

  // ------------------------------------------------------------------ map
  var M = D.map;
  var canvas = document.getElementById("map");
  if (!M || !canvas || !canvas.getContext) return;
  var ctx = canvas.getContext("2d");
  var N = M.nodes, A = M.airways, nN = N.x.length, nA = A.u.length;
  var W = 0, H = 0, dpr = 1, k = 1, cx = 0, cy = 0;
  var checkedColour = document.querySelector("input[name=colour]:checked");
  var colourBy = checkedColour ? checkedColour.value : "rule", showLabels = true, showUavs = true, marker = null;
  var R = D.replay, simT = 0, playing = false, lastFrame = 0;
  var hiNodes = [], hiAirways = [];  // the elements of the violation in view, outlined on the map

  // per airway: ends, unit normal (to the right of u -> v), bounding box
  var geo = new Float64Array(nA * 8);
  for (var e = 0; e < nA; e++) {
    var ax = N.x[A.u[e]], ay = N.y[A.u[e]], bx = N.x[A.v[e]], by = N.y[A.v[e]];
    var dx = bx - ax, dy = by - ay, L = Math.hypot(dx, dy) || 1;
    var half = A.s[e] / 2 + A.a[e];
    geo.set([ax, ay, bx, by, dy / L, -dx / L, Math.min(ax, bx) - half, Math.max(ax, bx) + half], e * 8);
  }
  // intersections drawn largest first, so that a small one inside a large one stays visible
  var order = [];
  for (var q = 0; q < nN; q++) order.push(q);
  order.sort(function (a, b) { return N.r[b] - N.r[a]; });
  var hatch = (function () {
    var c = document.createElement("canvas");
    c.width = c.height = 8;
    var g = c.getContext("2d");
    g.fillStyle = "#fbf5dc"; g.fillRect(0, 0, 8, 8);
    g.strokeStyle = "#e3d38f"; g.lineWidth = 2;
    g.beginPath(); g.moveTo(0, 8); g.lineTo(8, 0); g.moveTo(-2, 2); g.lineTo(2, -2); g.moveTo(6, 10); g.lineTo(10, 6); g.stroke();
    return ctx.createPattern(c, "repeat");
  })();

  function colourNode(i) { return colourBy === "rule" ? M.rule_colours[N.rule[i]] : (N.fail[i] ? M.fail_colour : M.pass_colour); }
  function colourAirway(e) { return colourBy === "rule" ? M.rule_colours[A.rule[e]] : (A.fail[e] ? M.fail_colour : M.pass_colour); }
  function sx(x) { return (x - cx) * k + W / 2; }
  function sy(y) { return H / 2 - (y - cy) * k; }

  function fit() {
    var b = M.bounds, w = Math.max(b[2] - b[0], 1e-6), h = Math.max(b[3] - b[1], 1e-6);
    k = 0.94 * Math.min(W / w, H / h);
    if (!isFinite(k) || k <= 0) k = 1;
    cx = (b[0] + b[2]) / 2; cy = (b[1] + b[3]) / 2;
  }
  function resize() {
    var r = canvas.getBoundingClientRect();
    var first = W === 0;
    dpr = window.devicePixelRatio || 1;
    W = Math.max(r.width, 10); H = Math.max(r.height, 10);
    canvas.width = Math.round(W * dpr); canvas.height = Math.round(H * dpr);
    if (first) fit();
    draw();
  }

  function draw() {
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = "#fbfcfd";
    ctx.fillRect(0, 0, W, H);
    var x0 = cx - W / 2 / k, x1 = cx + W / 2 / k, y0 = cy - H / 2 / k, y1 = cy + H / 2 / k;
    var thin = {}, wide = [];
    for (var e = 0; e < nA; e++) {
      var g = e * 8;
      if (A.vert[e]) continue;
      var half = A.s[e] / 2 + A.a[e];
      if (geo[g + 7] < x0 || geo[g + 6] > x1 || Math.max(geo[g + 1], geo[g + 3]) + half < y0 || Math.min(geo[g + 1], geo[g + 3]) - half > y1) continue;
      if (2 * half * k < 4) {
        var c = colourAirway(e);
        (thin[c] = thin[c] || []).push(e);
      } else wide.push(e);
    }
    // overview: one line per airway, as wide as the airway (at least a pixel)
    ctx.lineCap = "round";
    Object.keys(thin).forEach(function (c) {
      var list = thin[c], wmax = 0;
      ctx.beginPath();
      list.forEach(function (e) {
        var g = e * 8;
        wmax = Math.max(wmax, (A.s[e] + 2 * A.a[e]) * k);
        ctx.moveTo(sx(geo[g]), sy(geo[g + 1])); ctx.lineTo(sx(geo[g + 2]), sy(geo[g + 3]));
      });
      ctx.strokeStyle = c; ctx.lineWidth = Math.max(1.2, wmax); ctx.stroke();
    });
    // detail: both carriageways and the isolation strip
    ctx.lineCap = "butt";
    wide.forEach(function (e) {
      var g = e * 8, ax = sx(geo[g]), ay = sy(geo[g + 1]), bx = sx(geo[g + 2]), by = sy(geo[g + 3]);
      var nx = geo[g + 4] * k, ny = -geo[g + 5] * k, si = A.s[e] / 2, so = A.s[e] / 2 + A.a[e];
      function quad(p, q) {
        ctx.beginPath();
        ctx.moveTo(ax + nx * p, ay + ny * p); ctx.lineTo(bx + nx * p, by + ny * p);
        ctx.lineTo(bx + nx * q, by + ny * q); ctx.lineTo(ax + nx * q, ay + ny * q); ctx.closePath();
      }
      quad(-si, si); ctx.fillStyle = hatch; ctx.fill();
      var c = colourAirway(e);
      [[si, so], [-so, -si]].forEach(function (pq) {
        quad(pq[0], pq[1]);
        ctx.globalAlpha = 0.5; ctx.fillStyle = c; ctx.fill();
        ctx.globalAlpha = 1; ctx.strokeStyle = c; ctx.lineWidth = 1; ctx.stroke();
      });
      if (A.a[e] * k > 18) { // traffic direction: keep right
        var len = Math.hypot(bx - ax, by - ay), ux = (bx - ax) / len, uy = (by - ay) / len, m = (si + so) / 2;
        ctx.fillStyle = c;
        [[1, m], [-1, -m]].forEach(function (dm) {
          var px = (ax + bx) / 2 + nx * dm[1], py = (ay + by) / 2 + ny * dm[1], d = dm[0], s = Math.min(A.a[e] * k * 0.35, 12);
          ctx.beginPath();
          ctx.moveTo(px + ux * d * s, py + uy * d * s);
          ctx.lineTo(px - ux * d * s - uy * s * 0.6, py - uy * d * s + ux * s * 0.6);
          ctx.lineTo(px - ux * d * s + uy * s * 0.6, py - uy * d * s - ux * s * 0.6);
          ctx.closePath(); ctx.fill();
        });
      }
    });
    // intersections, as designed
    var labels = [];
    for (var oi = 0; oi < nN; oi++) {
      var i = order[oi];
      var r = N.r[i] * k, px = sx(N.x[i]), py = sy(N.y[i]);
      if (px + r < 0 || px - r > W || py + r < 0 || py - r > H) continue;
      var c = colourNode(i);
      ctx.beginPath(); ctx.arc(px, py, Math.max(r, 1.6), 0, 2 * Math.PI);
      if (r >= 1.6) {
        ctx.fillStyle = "#ffffff"; ctx.fill();
        ctx.globalAlpha = 0.3; ctx.fillStyle = c; ctx.fill(); ctx.globalAlpha = 1;
        ctx.strokeStyle = c; ctx.lineWidth = N.fail[i] && colourBy === "status" ? 2.5 : 1.5; ctx.stroke();
      } else { ctx.fillStyle = c; ctx.fill(); }
      if (showLabels && (r >= 9 || nN <= 40)) labels.push(i);
    }
    // vertical connectors: the footprint of the shaft (radius D/2)
    ctx.setLineDash([4, 3]);
    for (var e2 = 0; e2 < nA; e2++) {
      if (!A.vert[e2]) continue;
      var rr = A.D[e2] / 2 * k;
      if (rr < 2) continue;
      ctx.beginPath(); ctx.arc(sx(geo[e2 * 8]), sy(geo[e2 * 8 + 1]), rr, 0, 2 * Math.PI);
      ctx.strokeStyle = colourAirway(e2); ctx.lineWidth = 1.2; ctx.stroke();
    }
    ctx.setLineDash([]);
    if (R && showUavs) drawUavs();
    if (labels.length <= 3000) {
      ctx.font = "600 11px system-ui, sans-serif"; ctx.textAlign = "center"; ctx.textBaseline = "middle";
      ctx.lineWidth = 3; ctx.strokeStyle = "rgba(255,255,255,.9)"; ctx.fillStyle = "#1d232b";
      labels.sort(function (a, b) { return N.r[b] - N.r[a]; });
      var boxes = [];
      labels.forEach(function (i) {
        var px = sx(N.x[i]), py = sy(N.y[i]), w = ctx.measureText(N.id[i]).width / 2 + 3, h = 8;
        for (var b = 0; b < boxes.length; b++) {
          var o = boxes[b];
          if (Math.abs(o[0] - px) < o[2] + w && Math.abs(o[1] - py) < 2 * h) return; // would overlap: skip
        }
        boxes.push([px, py, w]);
        ctx.strokeText(N.id[i], px, py); ctx.fillText(N.id[i], px, py);
      });
    }
    drawHighlight();
    canvas.setAttribute("data-view", [cx, cy, k].join(","));  // the view (centre in m, px per m), for tests and tools
    if (marker) {
      ctx.setLineDash([6, 4]); ctx.strokeStyle = "#d62839"; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.arc(sx(marker[0]), sy(marker[1]), Math.max(marker[2] * k, 8), 0, 2 * Math.PI); ctx.stroke();
      ctx.setLineDash([]);
    }
    scaleBar();
  }

  function drawHighlight() {
    ctx.strokeStyle = "#1d232b"; ctx.lineWidth = 3;
    hiAirways.forEach(function (e) {
      var g = e * 8, ax = sx(geo[g]), ay = sy(geo[g + 1]), bx = sx(geo[g + 2]), by = sy(geo[g + 3]);
      var so = Math.max((A.s[e] / 2 + A.a[e]) * k, 3), nx = geo[g + 4], ny = -geo[g + 5];
      ctx.beginPath();
      ctx.moveTo(ax + nx * so, ay + ny * so); ctx.lineTo(bx + nx * so, by + ny * so);
      ctx.lineTo(bx - nx * so, by - ny * so); ctx.lineTo(ax - nx * so, ay - ny * so); ctx.closePath();
      ctx.stroke();
    });
    hiNodes.forEach(function (i) {
      ctx.beginPath(); ctx.arc(sx(N.x[i]), sy(N.y[i]), Math.max(N.r[i] * k, 5) + 2, 0, 2 * Math.PI); ctx.stroke();
    });
  }

  function scaleBar() {
    var target = 120 / k, p = Math.pow(10, Math.floor(Math.log10(target))), step = p;
    [1, 2, 5, 10].forEach(function (s) { if (s * p <= target) step = s * p; });
    var px = step * k, x = 14, y = H - 16;
    ctx.fillStyle = "rgba(255,255,255,.85)"; ctx.fillRect(x - 6, y - 20, px + 70, 30);
    ctx.strokeStyle = "#1d232b"; ctx.lineWidth = 2;
    ctx.beginPath(); ctx.moveTo(x, y - 5); ctx.lineTo(x, y); ctx.lineTo(x + px, y); ctx.lineTo(x + px, y - 5); ctx.stroke();
    ctx.fillStyle = "#1d232b"; ctx.font = "12px system-ui, sans-serif"; ctx.textAlign = "left"; ctx.textBaseline = "alphabetic";
    ctx.fillText((step >= 1000 ? step / 1000 + " km" : (+step.toPrecision(3)) + " m"), x + px + 6, y);
  }

  // ------------------------------------------------------------------ replay
  function frameAt(t) {
    var ts = R.t, lo = 0, hi = ts.length - 1;
    if (t <= ts[0]) return [0, 0];
    if (t >= ts[hi]) return [hi, 0];
    while (hi - lo > 1) { var mid = (lo + hi) >> 1; if (ts[mid] <= t) lo = mid; else hi = mid; }
    return [lo, (t - ts[lo]) / (ts[lo + 1] - ts[lo])];
  }
  function drawUavs() {
    var f = frameAt(simT), i0 = f[0], a = f[1], n = R.n, q = R.q, xy = R.xy, i1 = Math.min(i0 + 1, R.t.length - 1);
    var rad = Math.max(M.r_a / 2 * k, 3.5);
    for (var u = 0; u < n; u++) {
      var p = 2 * (i0 * n + u), x = xy[p], y = xy[p + 1];
      if (x === null || y === null) continue;
      var p1 = 2 * (i1 * n + u);
      if (a > 0 && xy[p1] !== null) { x += (xy[p1] - x) * a; y += (xy[p1 + 1] - y) * a; }
      var c = "#111";
      if (R.mode) {
        var md = R.mode[i0 * n + u];
        if (R.mode_colours[md] === null) continue;
        c = R.mode_colours[md] || "#111";
      }
      ctx.beginPath(); ctx.arc(sx(x * q), sy(y * q), rad, 0, 2 * Math.PI);
      ctx.fillStyle = c; ctx.fill(); ctx.strokeStyle = "#fff"; ctx.lineWidth = 1; ctx.stroke();
    }
  }
  var play = document.getElementById("play"), scrub = document.getElementById("scrub"), clock = document.getElementById("clock"), speed = document.getElementById("speed");
  function showTime() {
    if (!R) return;
    clock.textContent = simT.toFixed(1) + " s";
    scrub.value = String(frameAt(simT)[0]);
  }
  function tick(now) {
    if (!playing) return;
    var dt = lastFrame ? (now - lastFrame) / 1000 : 0;
    lastFrame = now;
    simT += dt * parseFloat(speed.value || "10");
    if (simT >= R.t[R.t.length - 1]) { simT = R.t[R.t.length - 1]; setPlaying(false); }
    showTime(); draw();
    if (playing) window.requestAnimationFrame(tick);
  }
  function setPlaying(on) {
    playing = on; lastFrame = 0;
    play.textContent = on ? "❚❚ pause" : "▶ play";
    if (on) {
      if (simT >= R.t[R.t.length - 1]) simT = R.t[0];
      window.requestAnimationFrame(tick);
    }
  }
  if (R && play) {
    simT = R.t[0];
    play.addEventListener("click", function () { setPlaying(!playing); });
    scrub.addEventListener("input", function () { simT = R.t[+scrub.value]; showTime(); draw(); });
    var su = document.getElementById("show-uavs");
    su.addEventListener("change", function () { showUavs = su.checked; draw(); });
    showTime();
  }

  // ------------------------------------------------------------------ interaction
  var drag = null, tip = document.getElementById("tip");
  canvas.addEventListener("pointerdown", function (ev) {
    drag = { x: ev.clientX, y: ev.clientY, cx: cx, cy: cy };
    canvas.setPointerCapture(ev.pointerId); canvas.classList.add("drag"); tip.hidden = true;
  });
  canvas.addEventListener("pointermove", function (ev) {
    if (drag) {
      cx = drag.cx - (ev.clientX - drag.x) / k; cy = drag.cy + (ev.clientY - drag.y) / k;
      draw(); return;
    }
    hover(ev);
  });
  function endDrag() { drag = null; canvas.classList.remove("drag"); }
  canvas.addEventListener("pointerup", endDrag);
  canvas.addEventListener("pointercancel", endDrag);
  canvas.addEventListener("pointerleave", function () { tip.hidden = true; });
  function zoomAt(f, px, py) {
    var wx = cx + (px - W / 2) / k, wy = cy - (py - H / 2) / k;
    k *= f;
    cx = wx - (px - W / 2) / k; cy = wy + (py - H / 2) / k;
    draw();
  }
  canvas.addEventListener("wheel", function (ev) {
    ev.preventDefault();
    var r = canvas.getBoundingClientRect();
    zoomAt(Math.exp(-ev.deltaY * (ev.deltaMode === 1 ? 0.05 : 0.0015)), ev.clientX - r.left, ev.clientY - r.top);
  }, { passive: false });
  document.getElementById("zoom-in").addEventListener("click", function () { zoomAt(1.6, W / 2, H / 2); });
  document.getElementById("zoom-out").addEventListener("click", function () { zoomAt(1 / 1.6, W / 2, H / 2); });
  document.getElementById("zoom-fit").addEventListener("click", function () { fit(); marker = null; hiNodes = []; hiAirways = []; draw(); });
  var sl = document.getElementById("show-labels");
  sl.addEventListener("change", function () { showLabels = sl.checked; draw(); });
  Array.prototype.forEach.call(document.querySelectorAll("input[name=colour]"), function (radio) {
    radio.addEventListener("change", function () {
      colourBy = radio.value;
      document.getElementById("legend-rule").hidden = colourBy !== "rule";
      document.getElementById("legend-status").hidden = colourBy !== "status";
      draw();
    });
  });
  function hover(ev) {
    var r = canvas.getBoundingClientRect(), px = ev.clientX - r.left, py = ev.clientY - r.top;
    var best = -1, bestD = Infinity;
    for (var i = 0; i < nN; i++) {
      var d = Math.hypot(sx(N.x[i]) - px, sy(N.y[i]) - py), reach = Math.max(N.r[i] * k, 7);
      if (d <= reach && d < bestD) { best = i; bestD = d; }
    }
    if (best < 0) { tip.hidden = true; return; }
    var rule = M.rules[N.rule[best]] || "—";
    tip.textContent = "node " + N.id[best] + " (" + M.kinds[N.kind[best]] + ")\nr_IT = " + N.r[best] + " m, binding " + rule + (N.fail[best] ? "\nfails a check" : "");
    tip.hidden = false;
    tip.style.left = Math.min(px + 14, W - 200) + "px"; tip.style.top = (py + 14) + "px";
  }
  function focusOn(x, y, rad) {
    // the place fills the middle third of the view: its neighbours stay in sight
    cx = x; cy = y; k = Math.min(W, H) / (3.4 * rad); marker = [x, y, rad];
    draw();
    canvas.scrollIntoView({ behavior: "smooth", block: "center", inline: "nearest" });
  }

  // a clicked row: the map at its place, its elements outlined, the row's values beside it
  var panel = document.getElementById("focus-panel"), current = null;
  function rowsOf(row) {
    var table = row.closest("table");
    return table && table.skdPager ? table.skdPager.rows() : Array.prototype.filter.call(row.parentNode.rows, function (r) { return !r.hidden; });
  }
  function fillPanel(row) {
    var table = row.closest("table"), heads = table.tHead ? table.tHead.rows[0].cells : [];
    var title = panel.querySelector("h3"), list = panel.querySelector("dl");
    var place = row.querySelector("td.place");
    function parts(cell) {  // a cell's own text, the note under it (span.sub) and what the note is (data-name)
      var sub = cell.querySelector(".sub"), all = cell.textContent;
      return sub ? [all.replace(sub.textContent, "").trim(), sub.textContent.trim(), sub.getAttribute("data-name")] : [all.trim(), ""];
    }
    function item(name, text) {
      var dt = document.createElement("dt"), dd = document.createElement("dd");
      dt.textContent = name; dd.textContent = text;
      list.appendChild(dt); list.appendChild(dd);
    }
    var head = parts(place || row.cells[0]);
    title.textContent = head[0];
    list.textContent = "";
    if (head[1]) item(head[2] || "what failed", head[1]);
    Array.prototype.forEach.call(row.cells, function (cell, i) {
      var name = heads[i] ? heads[i].textContent.replace(/[▲▼]/g, "").trim() : "";
      var text = parts(cell);
      if (!name || name === "#" || cell === place || !text[0]) return;
      item(name, text[1] ? text[0] + " — " + text[1] : text[0]);
    });
    var rows = rowsOf(row), at = rows.indexOf(row);
    panel.querySelector(".where").textContent = (at >= 0 ? "row " + (at + 1) + " of " + rows.length + " · " : "") +
      (table.id || "table").replace(/-table$/, "").replace(/-/g, " ");
    panel.querySelector(".prev").disabled = at <= 0;
    panel.querySelector(".next").disabled = at < 0 || at >= rows.length - 1;
    panel.hidden = false;
  }
  function select(row, scroll) {
    if (current) current.classList.remove("current");
    current = row;
    row.classList.add("current");
    var table = row.closest("table");
    if (table && table.skdPager) table.skdPager.reveal(row);
    var el = (row.getAttribute("data-el") || "|").split("|");
    hiNodes = el[0] ? el[0].split(" ").map(Number) : [];
    hiAirways = el[1] ? el[1].split(" ").map(Number) : [];
    if (panel) fillPanel(row);
    var f = row.getAttribute("data-f").split(",").map(parseFloat);
    if (scroll) focusOn(f[0], f[1], f[2]);
    else { cx = f[0]; cy = f[1]; k = Math.min(W, H) / (3.4 * f[2]); marker = f; draw(); }
  }
  function closePanel() {
    if (panel) panel.hidden = true;
    if (current) current.classList.remove("current");
    current = null; hiNodes = []; hiAirways = []; marker = null;
    draw();
  }
  if (panel) {
    panel.querySelector(".close").addEventListener("click", closePanel);
    panel.querySelector(".prev").addEventListener("click", function () {
      var rows = rowsOf(current), at = rows.indexOf(current);
      if (at > 0) select(rows[at - 1], false);
    });
    panel.querySelector(".next").addEventListener("click", function () {
      var rows = rowsOf(current), at = rows.indexOf(current);
      if (at >= 0 && at < rows.length - 1) select(rows[at + 1], false);
    });
    panel.querySelector(".back").addEventListener("click", function () {
      if (current) current.scrollIntoView({ behavior: "smooth", block: "center" });
    });
    document.addEventListener("keydown", function (ev) { if (ev.key === "Escape" && !panel.hidden) closePanel(); });
  }
  document.addEventListener("click", function (ev) {
    var row = ev.target.closest ? ev.target.closest("tr[data-f]") : null;
    if (!row) return;
    select(row, true);
  });
  if (window.ResizeObserver) new ResizeObserver(resize).observe(canvas); else window.addEventListener("resize", resize);
  resize();
})();
