// Interactive plots of a report page (src/report/chart.rs): SVG drawn from
// the JSON of each figure's <script class="chart-data">, no library. Text
// from the data is set with textContent only. A point under the pointer
// shows its series, label and values; a legend entry hides or shows its
// series; an axis that starts on a log scale can be switched to linear.
// The location hash `#hide=F:S` hides series S of chart F and
// `#linear=F` starts chart F on linear axes (joined by `&`).
(function () {
  'use strict';
  var NS = 'http://www.w3.org/2000/svg';
  var PALETTE = ['#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b',
    '#e377c2', '#7f7f7f', '#bcbd22', '#17becf'];
  var W = 900, H = 440, M = { l: 78, r: 16, t: 12, b: 58 };
  function colour(i) { return PALETTE[i % PALETTE.length]; }
  function ok(v) { return v !== null && v !== undefined && isFinite(v); }
  function el(name, attrs, parent) {
    var e = document.createElementNS(NS, name);
    Object.keys(attrs || {}).forEach(function (k) { e.setAttribute(k, attrs[k]); });
    if (parent) { parent.appendChild(e); }
    return e;
  }
  function html(name, cls, parent, text) {
    var e = document.createElement(name);
    if (cls) { e.className = cls; }
    if (text !== undefined) { e.textContent = text; }
    if (parent) { parent.appendChild(e); }
    return e;
  }
  function fmt(v) {
    if (!ok(v)) { return '\u2013'; }
    var a = Math.abs(v);
    if (a !== 0 && (a >= 1e6 || a < 1e-3)) { return v.toExponential(3).replace(/\.?0+e/, 'e'); }
    return String(Number(v.toPrecision(4)));
  }
  function hashList(key) {
    var out = [], re = new RegExp('(?:^|[#&])' + key + '=([^&]*)', 'g'), m;
    while ((m = re.exec(location.hash)) !== null) { out.push(decodeURIComponent(m[1])); }
    return out;
  }

  // A scale: domain [lo, hi] (log10 of it when log) onto pixels [p0, p1].
  function scale(lo, hi, log, p0, p1) {
    var f = log ? function (v) { return Math.log10(v); } : function (v) { return v; };
    var a = f(lo), b = f(hi);
    if (!(b > a)) { a -= 0.5; b += 0.5; }
    var s = function (v) { return p0 + (f(v) - a) / (b - a) * (p1 - p0); };
    s.log = log; s.lo = log ? Math.pow(10, a) : a; s.hi = log ? Math.pow(10, b) : b;
    return s;
  }
  function ticks(s) {
    var out = [];
    if (s.log) {
      var e0 = Math.floor(Math.log10(s.lo)), e1 = Math.ceil(Math.log10(s.hi));
      var every = Math.max(1, Math.ceil((e1 - e0) / 8));
      var mult = e1 - e0 <= 2 ? [1, 2, 5] : [1];
      for (var e = e0; e <= e1; e += every) {
        mult.forEach(function (m) { var v = m * Math.pow(10, e); if (v >= s.lo && v <= s.hi) { out.push(v); } });
      }
      return out;
    }
    var span = s.hi - s.lo, raw = span / 6, p = Math.pow(10, Math.floor(Math.log10(raw)));
    var step = [1, 2, 2.5, 5, 10].map(function (k) { return k * p; }).filter(function (k) { return k >= raw; })[0] || p * 10;
    for (var v = Math.ceil(s.lo / step) * step; v <= s.hi + 1e-9 * span; v += step) { out.push(Math.abs(v) < 1e-12 * span ? 0 : v); }
    return out;
  }
  function domain(values, log) {
    var lo = Infinity, hi = -Infinity;
    values.forEach(function (v) { if (ok(v) && (!log || v > 0)) { lo = Math.min(lo, v); hi = Math.max(hi, v); } });
    if (!isFinite(lo)) { return log ? [1, 10] : [0, 1]; }
    if (log) {
      var l0 = Math.log10(lo), l1 = Math.log10(hi), pad = Math.max(0.05, 0.04 * (l1 - l0));
      return [Math.pow(10, l0 - pad), Math.pow(10, l1 + pad)];
    }
    var padL = (hi - lo) * 0.04 || Math.max(0.5, Math.abs(lo) * 0.1);
    return [lo - padL, hi + padL];
  }

  function setup(fig, index) {
    var C = JSON.parse(fig.querySelector('script.chart-data').textContent);
    var S = C.series || [];
    var hidden = S.map(function () { return false; });
    hashList('hide').forEach(function (v) {
      var p = v.split(':');
      if (Number(p[0]) === index && Number(p[1]) < S.length) { hidden[Number(p[1])] = true; }
    });
    var logX = !!C.x.log, logY = !!C.y.log;
    if (hashList('linear').some(function (v) { return Number(v) === index; })) { logX = false; logY = false; }
    var box = html('div', 'chart', null);
    var bar = html('div', 'chart-bar', box);
    var legend = S.map(function (s, k) {
      var b = html('button', 'chart-legend', bar);
      b.type = 'button';
      b.setAttribute('data-series', String(k));
      var sw = html('span', 'chart-swatch', b); sw.style.background = colour(k);
      html('span', null, b, s.name);
      b.title = 'hide or show this series';
      b.addEventListener('click', function () { hidden[k] = !hidden[k]; draw(); });
      return b;
    });
    var scaleBtns = [];
    [['x', C.x], ['y', C.y]].forEach(function (a) {
      if (!a[1].toggle) { return; }
      var b = html('button', 'chart-scale', bar);
      b.type = 'button';
      b.setAttribute('data-axis', a[0]);
      b.addEventListener('click', function () {
        if (a[0] === 'x') { logX = !logX; } else { logY = !logY; }
        draw();
      });
      scaleBtns.push([b, a[0]]);
    });
    var svg = el('svg', { viewBox: '0 0 ' + W + ' ' + H, role: 'img', class: 'chart-svg' });
    svg.setAttribute('aria-label', C.title);
    box.appendChild(svg);
    var tip = html('div', 'chart-tip', box);
    tip.hidden = true;
    if (C.note) { html('p', 'chart-note', box, C.note); }
    var img = fig.querySelector('img');
    fig.insertBefore(box, fig.firstChild);
    if (img) { img.hidden = true; }
    var drawn = [];  // [px, py, series, index] of every visible point

    function draw() {
      while (svg.firstChild) { svg.removeChild(svg.firstChild); }
      drawn = [];
      legend.forEach(function (b, k) {
        b.setAttribute('aria-pressed', hidden[k] ? 'false' : 'true');
        b.classList.toggle('off', hidden[k]);
      });
      scaleBtns.forEach(function (p) {
        var isLog = p[1] === 'x' ? logX : logY;
        p[0].textContent = p[1] + ': ' + (isLog ? 'log' : 'linear') + ' scale';
        p[0].title = 'switch the ' + p[1] + ' axis to a ' + (isLog ? 'linear' : 'log') + ' scale';
      });
      var vis = S.map(function (s, k) { return k; }).filter(function (k) { return !hidden[k]; });
      var xs = [], ys = [];
      vis.forEach(function (k) {
        var s = S[k];
        xs = xs.concat(s.x); ys = ys.concat(s.y);
        if (s.lo) { ys = ys.concat(s.lo, s.hi); }
        (s.boxes || []).forEach(function (b) { ys.push(b.min, b.max); });
      });
      if (ok(C.vline)) { xs.push(C.vline); }
      var px0 = M.l, px1 = W - M.r, py0 = H - M.b, py1 = M.t;
      var sx, sy;
      var isBox = C.mark === 'box';
      if (isBox) {
        sx = scale(0, Math.max(1, C.groups.length), false, px0, px1);
      } else {
        var dx = domain(xs, logX);
        if (C.mark === 'step' && logX) { dx[0] = Math.min(dx[0], 1); }
        sx = scale(dx[0], dx[1], logX, px0, px1);
      }
      var dy = C.mark === 'step' && !logY ? [-0.02, 1.02] : domain(ys, logY);
      sy = scale(dy[0], dy[1], logY, py0, py1);
      axes(sx, sy, isBox, px0, px1, py0, py1);
      var clip = 'chart-clip-' + index;
      var defs = el('defs', {}, svg);
      el('rect', { x: px0, y: py1, width: px1 - px0, height: py0 - py1 }, el('clipPath', { id: clip }, defs));
      var plot = el('g', { 'clip-path': 'url(#' + clip + ')' }, svg);
      if (ok(C.vline)) {
        el('line', { x1: sx(C.vline), x2: sx(C.vline), y1: py0, y2: py1, stroke: '#d62728', 'stroke-dasharray': '6 4', 'stroke-width': 1.5 }, plot);
      }
      // A box chart gives each group's visible series with data a slot.
      var slots = {};
      if (isBox) {
        vis.forEach(function (k) {
          (S[k].boxes || []).forEach(function (b) { (slots[b.g] = slots[b.g] || []).push(k); });
        });
      }
      vis.forEach(function (k) {
        var g = el('g', { class: 'series', 'data-series': String(k) }, plot);
        if (isBox) { drawBoxes(g, S[k], k, slots, sx, sy, logY); }
        else { drawLine(g, S[k], k, sx, sy, logX, logY, px1); }
      });
      if (!vis.length) {
        var t = el('text', { x: (px0 + px1) / 2, y: (py0 + py1) / 2, 'text-anchor': 'middle', fill: '#57606a' }, svg);
        t.textContent = 'every series is hidden: click a legend entry to show it';
      }
      fig.setAttribute('data-chart-drawn', String(vis.length));
    }

    function axes(sx, sy, isBox, px0, px1, py0, py1) {
      var g = el('g', { class: 'axes', 'font-size': 12, fill: '#1b1f24' }, svg);
      el('rect', { x: px0, y: py1, width: px1 - px0, height: py0 - py1, fill: 'none', stroke: '#8c959f' }, g);
      ticks(sy).forEach(function (v) {
        var y = sy(v);
        el('line', { x1: px0, x2: px1, y1: y, y2: y, stroke: '#eaeef2' }, g);
        var t = el('text', { x: px0 - 6, y: y + 4, 'text-anchor': 'end', class: 'tick-y' }, g);
        t.textContent = fmt(v);
      });
      if (isBox) {
        C.groups.forEach(function (name, i) {
          var t = el('text', { x: sx(i + 0.5), y: py0 + 18, 'text-anchor': 'middle', class: 'tick-x' }, g);
          t.textContent = name.length > 24 ? name.slice(0, 23) + '\u2026' : name;
          var title = el('title', {}, t); title.textContent = name;
          if (i > 0) { el('line', { x1: sx(i), x2: sx(i), y1: py0, y2: py1, stroke: '#eaeef2' }, g); }
        });
      } else {
        ticks(sx).forEach(function (v) {
          var x = sx(v);
          el('line', { x1: x, x2: x, y1: py0, y2: py1, stroke: '#eaeef2' }, g);
          var t = el('text', { x: x, y: py0 + 18, 'text-anchor': 'middle', class: 'tick-x' }, g);
          t.textContent = fmt(v);
        });
      }
      var xl = el('text', { x: (px0 + px1) / 2, y: H - 12, 'text-anchor': 'middle', 'font-size': 13 }, g);
      xl.textContent = C.x.label + (!isBox && logX ? ' (log scale)' : '');
      var yl = el('text', { transform: 'translate(16 ' + (py0 + py1) / 2 + ') rotate(-90)', 'text-anchor': 'middle', 'font-size': 13 }, g);
      yl.textContent = C.y.label + (logY ? ' (log scale)' : '');
    }

    function usable(v, log) { return ok(v) && (!log || v > 0); }
    function drawLine(g, s, k, sx, sy, logX, logY, right) {
      var c = colour(k), n = s.x.length, i;
      if (s.lo && C.mark === 'line') {
        // The band, interrupted where lo or hi is missing.
        var run = [];
        var flush = function () {
          if (run.length > 1) {
            var d = run.map(function (p, j) { return (j ? 'L' : 'M') + sx(p[0]) + ' ' + sy(p[2]); }).join('') +
              run.slice().reverse().map(function (p) { return 'L' + sx(p[0]) + ' ' + sy(p[1]); }).join('') + 'Z';
            el('path', { d: d, fill: c, 'fill-opacity': 0.15, stroke: 'none' }, g);
          }
          run = [];
        };
        for (i = 0; i < n; i++) {
          if (usable(s.x[i], logX) && usable(s.lo[i], logY) && usable(s.hi[i], logY)) { run.push([s.x[i], s.lo[i], s.hi[i]]); }
          else { flush(); }
        }
        flush();
      }
      var d = '', started = false, lastY = null;
      for (i = 0; i < n; i++) {
        if (!usable(s.x[i], logX) || !usable(s.y[i], logY)) { started = false; continue; }
        var x = sx(s.x[i]), y = sy(s.y[i]);
        if (C.mark === 'step' && started) { d += 'H' + x + 'V' + y; }
        else { d += (started ? 'L' : 'M') + x + ' ' + y; }
        started = true; lastY = y;
        drawn.push([x, y, k, i]);
        if (C.mark === 'line' && n <= 60) { el('circle', { cx: x, cy: y, r: 3, fill: c }, g); }
      }
      if (C.mark === 'step' && started) { d += 'H' + right; }
      if (d) { el('path', { d: d, fill: 'none', stroke: c, 'stroke-width': 2 }, g); }
      return lastY;
    }
    function jitter(i) { var h = Math.sin(i * 12.9898 + 78.233) * 43758.5453; return h - Math.floor(h) - 0.5; }
    function drawBoxes(g, s, k, slots, sx, sy, logY) {
      var c = colour(k), unit = sx(1) - sx(0);
      function width(grp) { return 0.8 * unit / Math.max(1, (slots[grp] || []).length); }
      function cx(grp) {
        var at = Math.max(0, (slots[grp] || []).indexOf(k));
        return sx(grp) + 0.1 * unit + (at + 0.5) * width(grp);
      }
      (s.boxes || []).forEach(function (b) {
        if (!usable(b.min, logY)) { return; }
        var x = cx(b.g), hw = Math.min(0.3 * width(b.g), 40);
        el('line', { x1: x, x2: x, y1: sy(b.min), y2: sy(b.p95), stroke: c, 'stroke-width': 1.5 }, g);
        el('rect', { x: x - hw, y: sy(b.q3), width: 2 * hw, height: Math.max(1, sy(b.q1) - sy(b.q3)), fill: c, 'fill-opacity': 0.18, stroke: c, 'stroke-width': 1.5 }, g);
        el('line', { x1: x - hw, x2: x + hw, y1: sy(b.median), y2: sy(b.median), stroke: c, 'stroke-width': 3 }, g);
        el('circle', { cx: x, cy: sy(b.max), r: 4, fill: 'none', stroke: c, 'stroke-width': 1.5 }, g);
      });
      for (var i = 0; i < s.x.length; i++) {
        if (!usable(s.y[i], logY)) { continue; }
        var px = cx(s.x[i]) + jitter(i) * Math.min(0.5 * width(s.x[i]), 60), py = sy(s.y[i]);
        el('circle', { cx: px, cy: py, r: 2.2, fill: c, 'fill-opacity': 0.55 }, g);
        drawn.push([px, py, k, i]);
      }
    }

    function nearest(mx, my) {
      var best = null, bd = 14 * 14;
      drawn.forEach(function (p) {
        var d = (p[0] - mx) * (p[0] - mx) + (p[1] - my) * (p[1] - my);
        if (d < bd) { bd = d; best = p; }
      });
      return best;
    }
    function describe(p) {
      var s = S[p[2]], i = p[3], lines = [s.name];
      if (s.label && s.label[i]) { lines.push(s.label[i]); }
      if (C.mark === 'box') {
        lines.push((C.groups[s.x[i]] || '') + ': ' + fmt(s.y[i]));
      } else {
        lines.push(C.x.label + ' = ' + fmt(s.x[i]));
        lines.push(C.y.label + ' = ' + fmt(s.y[i]) +
          (s.lo && (ok(s.lo[i]) || ok(s.hi[i])) ? ' [' + fmt(s.lo[i]) + ', ' + fmt(s.hi[i]) + ']' : ''));
      }
      return lines;
    }
    function showTip(p) {
      if (!p) { tip.hidden = true; return; }
      while (tip.firstChild) { tip.removeChild(tip.firstChild); }
      describe(p).forEach(function (line, j) { html('div', j ? null : 'chart-tip-head', tip, line); });
      var r = svg.getBoundingClientRect(), f = r.width / W;
      tip.style.left = Math.min(r.width - 10, p[0] * f + 12) + 'px';
      tip.style.top = Math.max(0, p[1] * f - 10) + 'px';
      tip.hidden = false;
      tip.setAttribute('data-series', String(p[2]));
      tip.setAttribute('data-index', String(p[3]));
    }
    svg.addEventListener('mousemove', function (e) {
      var r = svg.getBoundingClientRect(), f = W / r.width;
      showTip(nearest((e.clientX - r.left) * f, (e.clientY - r.top) * f));
    });
    svg.addEventListener('mouseleave', function () { tip.hidden = true; });
    // For a test or a link: the tooltip of point i of series s.
    fig.chartPoint = function (s, i) {
      var p = drawn.filter(function (q) { return q[2] === s && q[3] === i; })[0];
      showTip(p || null);
      return p ? [p[0], p[1]] : null;
    };
    draw();
    fig.setAttribute('data-chart-ready', '1');
  }

  Array.prototype.forEach.call(document.querySelectorAll('figure.has-chart'), function (fig, i) {
    try { setup(fig, i); } catch (e) {
      // The SVG stays the figure; the error is reported, not hidden.
      fig.setAttribute('data-chart-error', String(e && e.message));
      var img = fig.querySelector('img');
      if (img) { img.hidden = false; }
      if (window.console) { console.error('chart ' + i + ': ' + (e && e.message)); }
    }
  });
})();
