// Mission replay (src/report/replay.rs): plain canvas 2D, no library.
// Data: the JSON of #replay-data (Replay::json). Text from the data is set
// with textContent only.
(function () {
  'use strict';
  // Each replay section carries this script; the first run sets up the
  // sections parsed so far, later ones the rest. `first`: the page's first
  // replay (it alone scrolls into view for #frame=N and runs #bench-play).
  var pageFirst = document.querySelector('section.replay');
  Array.prototype.forEach.call(document.querySelectorAll('section.replay'), function (root) {
    if (root.getAttribute('data-replay-ready')) { return; }
    var dataEl = root.querySelector('script.replay-data');
    if (dataEl) { setup(root, dataEl, root === pageFirst); }
  });

  function setup(root, dataEl, first) {
    var D = JSON.parse(dataEl.textContent);
    var map = root.querySelector('.replay-map');
    var ser = root.querySelector('.replay-series');
    var scrub = root.querySelector('.replay-scrub');
    var speedSel = root.querySelector('.replay-speed');
    var clock = root.querySelector('.replay-clock');
    var playBtn = root.querySelector('.replay-play');
    root.querySelector('.replay-title').textContent = D.name;

    var F = D.frames.length, K = D.horizon, dt = D.dt > 0 ? D.dt : 1;
    var TRAIL = 60, DRONE_TRAIL = 8, FADE = 3;
    var PALETTE = ['#1f77b4', '#ff7f0e', '#2ca02c', '#d62728', '#9467bd', '#8c564b',
      '#e377c2', '#7f7f7f', '#bcbd22', '#17becf'];
    var VIRIDIS = [[68, 1, 84], [59, 82, 139], [33, 145, 140], [94, 201, 98], [253, 231, 37]];
    function agentColour(i) { return PALETTE[i % PALETTE.length]; }
    function altColour(z, alpha) {
      var lo = D.alt[0], hi = D.alt[1];
      var t = hi > lo ? (z - lo) / (hi - lo) : 0.5;
      t = Math.max(0, Math.min(1, t)) * (VIRIDIS.length - 1);
      var i = Math.min(VIRIDIS.length - 2, Math.floor(t)), u = t - i;
      var a = VIRIDIS[i], b = VIRIDIS[i + 1];
      return 'rgba(' + Math.round(a[0] + u * (b[0] - a[0])) + ',' + Math.round(a[1] + u * (b[1] - a[1])) +
        ',' + Math.round(a[2] + u * (b[2] - a[2])) + ',' + alpha + ')';
    }
    function ok(v) { return v !== null && v !== undefined && isFinite(v); }

    // --- views of the map: the whole mission, or following the action (the
    // drones' footprints and the true castaway positions of the frames within
    // FOLLOW steps either side, so the view glides instead of jumping).
    var FOLLOW = 25;
    function emptyBox() { return [Infinity, -Infinity, Infinity, -Infinity]; }
    function grow(b, x, y, rx, ry) {
      if (!ok(x) || !ok(y)) { return; }
      b[0] = Math.min(b[0], x - rx); b[1] = Math.max(b[1], x + rx);
      b[2] = Math.min(b[2], y - ry); b[3] = Math.max(b[3], y + ry);
    }
    function union(a, b) {
      return [Math.min(a[0], b[0]), Math.max(a[1], b[1]), Math.min(a[2], b[2]), Math.max(a[3], b[3])];
    }
    var frameBox = [];
    for (var f = 0; f < F; f++) {
      var b = emptyBox(), st = D.frames[f];
      D.agents.forEach(function (a) {
        if (ok(a.z[st])) { grow(b, a.x[st], a.y[st], a.z[st] * D.fov[0], a.z[st] * D.fov[1]); }
      });
      D.targets.forEach(function (t) { grow(b, t.xt[f], t.yt[f], 0, 0); });
      frameBox.push(b);
    }
    var whole = frameBox.reduce(union, emptyBox());
    if (!isFinite(whole[0])) { whole = [-50, 50, -50, 50]; }
    var win = Math.max(1, Math.ceil(FOLLOW / Math.max(1, D.stride)));
    var followBox = frameBox.map(function (b, f) {
      var u = emptyBox();
      for (var k = Math.max(0, f - win); k <= Math.min(F - 1, f + win); k++) { u = union(u, frameBox[k]); }
      return isFinite(u[0]) ? u : whole;
    });
    function padded(b) {
      var px = Math.max(3, 0.06 * (b[1] - b[0])), py = Math.max(3, 0.06 * (b[3] - b[2]));
      var out = [b[0] - px, b[1] + px, b[2] - py, b[3] + py];
      // At least 30 m across, so a lone drone is not blown up.
      var cx = 0.5 * (out[0] + out[1]), cy = 0.5 * (out[2] + out[3]);
      var hx = Math.max(15, 0.5 * (out[1] - out[0])), hy = Math.max(15, 0.5 * (out[3] - out[2]));
      return [cx - hx, cx + hx, cy - hy, cy + hy];
    }
    var following = true;
    var bx0 = 0, bx1 = 1, by0 = 0, by1 = 1;
    function setView(f) {
      var b = padded(following ? followBox[f] : whole);
      bx0 = b[0]; bx1 = b[1]; by0 = b[2]; by1 = b[3];
      scale = Math.min((W - 20) / (bx1 - bx0), (H - 20) / (by1 - by0));
      ox = (W - (bx1 - bx0) * scale) / 2 - 0;
      oy = H - (H - (by1 - by0) * scale) / 2;
    }

    // --- geometry of the canvases (CSS pixels; drawn at devicePixelRatio).
    var dpr = Math.max(1, Math.min(3, window.devicePixelRatio || 1));
    var W = 0, H = 0, scale = 1, ox = 0, oy = 0;
    var SW = 0, SH = 0, seriesBg = null, plot = null;
    function sx(x) { return ox + (x - bx0) * scale; }
    function sy(y) { return oy - (y - by0) * scale; }
    function layout() {
      W = Math.max(320, map.parentNode.clientWidth || 900);
      H = Math.round(Math.max(320, Math.min(0.62 * W, 640)));
      map.width = Math.round(W * dpr); map.height = Math.round(H * dpr);
      map.style.height = H + 'px';
      SW = Math.max(320, ser.clientWidth || W); SH = 300;
      ser.width = Math.round(SW * dpr); ser.height = Math.round(SH * dpr);
      seriesBg = seriesBackground();
    }

    function niceStep(span, n) {
      var raw = span / n, p = Math.pow(10, Math.floor(Math.log10(raw))), m = raw / p;
      return (m < 1.5 ? 1 : m < 3.5 ? 2 : m < 7.5 ? 5 : 10) * p;
    }
    function fmt(v) {
      var a = Math.abs(v);
      if (a === 0) { return '0'; }
      if (a >= 1e5 || a < 1e-2) { return v.toExponential(1); }
      return String(Math.round(v * 100) / 100);
    }

    // Sea and grid with metre labels (under everything).
    function drawGrid(g) {
      g.fillStyle = '#eef4f9'; g.fillRect(0, 0, W, H);
      var step = niceStep(Math.max(bx1 - bx0, by1 - by0), 8);
      g.strokeStyle = '#d5e1ec'; g.lineWidth = 1; g.fillStyle = '#6e7781';
      g.font = '11px system-ui,sans-serif';
      for (var x = Math.ceil(bx0 / step) * step; x <= bx1; x += step) {
        g.beginPath(); g.moveTo(sx(x), 0); g.lineTo(sx(x), H); g.stroke();
        g.fillText(fmt(x) + ' m', sx(x) + 3, H - 4);
      }
      for (var y = Math.ceil(by0 / step) * step; y <= by1; y += step) {
        g.beginPath(); g.moveTo(0, sy(y)); g.lineTo(W, sy(y)); g.stroke();
        g.fillText(fmt(y) + ' m', 3, sy(y) - 3);
      }
    }
    // The altitude colour bar, bottom right (over everything).
    function drawColourBar(g) {
      var bw = 150, bh = 10, x0 = W - bw - 16, y0 = H - 34;
      g.fillStyle = 'rgba(255,255,255,0.85)'; g.fillRect(x0 - 8, y0 - 18, bw + 16, bh + 36);
      var grad = g.createLinearGradient(x0, 0, x0 + bw, 0);
      for (var i = 0; i < VIRIDIS.length; i++) {
        grad.addColorStop(i / (VIRIDIS.length - 1), altColour(D.alt[0] + (D.alt[1] - D.alt[0]) * i / (VIRIDIS.length - 1), 1));
      }
      g.fillStyle = grad; g.fillRect(x0, y0, bw, bh);
      g.fillStyle = '#3d444d'; g.font = '11px system-ui,sans-serif';
      g.fillText('footprint altitude', x0, y0 - 5);
      g.fillText(fmt(D.alt[0]) + ' m', x0, y0 + bh + 12);
      var hiTxt = fmt(D.alt[1]) + ' m';
      g.fillText(hiTxt, x0 + bw - g.measureText(hiTxt).width, y0 + bh + 12);
    }

    // --- per-frame drawing.
    var ctx = map.getContext('2d');
    function ellipse2s(g, cx, cy, pxx, pxy, pyy) {
      if (!ok(pxx) || !ok(pxy) || !ok(pyy)) { return false; }
      var m = 0.5 * (pxx + pyy), d = Math.sqrt(0.25 * (pxx - pyy) * (pxx - pyy) + pxy * pxy);
      var l1 = Math.max(0, m + d), l2 = Math.max(0, m - d);
      var th = 0.5 * Math.atan2(2 * pxy, pxx - pyy);
      var r1 = 2 * Math.sqrt(l1) * scale, r2 = 2 * Math.sqrt(l2) * scale;
      if (!isFinite(r1) || r1 > 1e6) { return false; }
      g.beginPath();
      g.ellipse(sx(cx), sy(cy), Math.max(r1, 0.5), Math.max(r2, 0.5), -th, 0, 2 * Math.PI);
      return true;
    }
    function drawMap(f) {
      var step = D.frames[f];
      ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      setView(f);
      drawGrid(ctx);
      ctx.lineJoin = 'round';
      // Footprints under everything else.
      D.agents.forEach(function (a) {
        var z = a.z[step];
        if (!ok(z)) { return; }
        var lx = z * D.fov[0], ly = z * D.fov[1];
        var x = sx(a.x[step] - lx), y = sy(a.y[step] + ly), w = 2 * lx * scale, h = 2 * ly * scale;
        ctx.fillStyle = altColour(z, 0.16); ctx.fillRect(x, y, w, h);
        ctx.strokeStyle = altColour(z, 0.9); ctx.lineWidth = 1.5; ctx.strokeRect(x, y, w, h);
      });
      // Recent true tracks of the castaways.
      var f0 = Math.max(0, f - Math.ceil(TRAIL / Math.max(1, D.stride)));
      ctx.strokeStyle = 'rgba(87,96,106,0.45)'; ctx.lineWidth = 1;
      D.targets.forEach(function (t) {
        ctx.beginPath();
        var pen = false;
        for (var k = f0; k <= f; k++) {
          if (!ok(t.xt[k])) { pen = false; continue; }
          if (pen) { ctx.lineTo(sx(t.xt[k]), sy(t.yt[k])); } else { ctx.moveTo(sx(t.xt[k]), sy(t.yt[k])); pen = true; }
        }
        ctx.stroke();
      });
      // Recent drone tracks.
      var s0 = Math.max(0, step - DRONE_TRAIL);
      ctx.lineWidth = 1.2;
      D.agents.forEach(function (a) {
        ctx.strokeStyle = agentColour(a.id); ctx.globalAlpha = 0.35;
        ctx.beginPath();
        var pen = false;
        for (var s = s0; s <= step; s++) {
          if (!ok(a.x[s])) { pen = false; continue; }
          if (pen) { ctx.lineTo(sx(a.x[s]), sy(a.y[s])); } else { ctx.moveTo(sx(a.x[s]), sy(a.y[s])); pen = true; }
        }
        ctx.stroke();
      });
      ctx.globalAlpha = 1;
      // Planned horizon paths (applied plans of this step's solves).
      ctx.setLineDash([5, 4]); ctx.lineWidth = 1.6;
      (D.plans[f] || []).forEach(function (p) {
        var a = D.agents[p[0]];
        if (!a || !ok(a.x[step])) { return; }
        ctx.strokeStyle = agentColour(p[0]);
        ctx.beginPath(); ctx.moveTo(sx(a.x[step]), sy(a.y[step]));
        for (var i = 1; i + 1 < p.length; i += 2) { ctx.lineTo(sx(p[i]), sy(p[i + 1])); }
        ctx.stroke();
      });
      ctx.setLineDash([]);
      // Detections: this frame's, and fading ones of the frames before.
      for (var back = FADE - 1; back >= 0; back--) {
        var det = D.det[f - back];
        if (!det) { continue; }
        ctx.globalAlpha = back === 0 ? 1 : 0.35 / back;
        ctx.strokeStyle = '#1a7f37'; ctx.fillStyle = '#1a7f37'; ctx.lineWidth = 1.2;
        for (var i = 0; i + 4 < det.length; i += 5) {
          var a = D.agents[det[i + 1]], s = det[i];
          if (!a || !ok(a.x[s])) { continue; }
          ctx.beginPath(); ctx.moveTo(sx(a.x[s]), sy(a.y[s])); ctx.lineTo(sx(det[i + 3]), sy(det[i + 4])); ctx.stroke();
          ctx.beginPath(); ctx.arc(sx(det[i + 3]), sy(det[i + 4]), 2.5, 0, 2 * Math.PI); ctx.fill();
        }
      }
      ctx.globalAlpha = 1;
      // Castaways: ellipse, estimate, truth, lost marks. With many lost, their
      // (huge) ellipses and labels would hide the map: rings and lines only.
      var lost = 0, manyLost = 0;
      D.targets.forEach(function (t) { if (t.lost.charAt(f) === '1') { manyLost++; } });
      manyLost = manyLost > 12;
      D.targets.forEach(function (t) {
        var xt = t.xt[f], yt = t.yt[f], xe = t.xe[f], ye = t.ye[f];
        if (!ok(xt)) { return; }
        var isLost = t.lost.charAt(f) === '1';
        if (isLost) { lost++; }
        var col = isLost ? '#d1242f' : '#1f6feb';
        if (ok(xe)) {
          ctx.strokeStyle = col; ctx.lineWidth = isLost ? 1.6 : 1.2;
          // A lost castaway's ellipse can cover the map: outline only, dashed.
          if (!(isLost && manyLost) && ellipse2s(ctx, xe, ye, t.p[3 * f], t.p[3 * f + 1], t.p[3 * f + 2])) {
            if (isLost) { ctx.setLineDash([6, 4]); ctx.stroke(); ctx.setLineDash([]); }
            else { ctx.fillStyle = 'rgba(31,111,235,0.10)'; ctx.fill(); ctx.stroke(); }
          }
          ctx.beginPath(); ctx.moveTo(sx(xt), sy(yt)); ctx.lineTo(sx(xe), sy(ye)); ctx.stroke();
          var ex = sx(xe), ey = sy(ye);
          ctx.lineWidth = 2;
          ctx.beginPath(); ctx.moveTo(ex - 4, ey - 4); ctx.lineTo(ex + 4, ey + 4);
          ctx.moveTo(ex - 4, ey + 4); ctx.lineTo(ex + 4, ey - 4); ctx.stroke();
        }
        ctx.fillStyle = '#1b1f24';
        ctx.beginPath(); ctx.arc(sx(xt), sy(yt), 3, 0, 2 * Math.PI); ctx.fill();
        if (isLost) {
          ctx.strokeStyle = '#d1242f'; ctx.lineWidth = 2;
          ctx.beginPath(); ctx.arc(sx(xt), sy(yt), 8, 0, 2 * Math.PI); ctx.stroke();
          if (!manyLost) {
            ctx.fillStyle = '#d1242f'; ctx.font = 'bold 11px system-ui,sans-serif';
            ctx.fillText('lost ' + t.id, sx(xt) + 10, sy(yt) - 6);
          }
        }
      });
      // Drones on top.
      ctx.font = 'bold 10px system-ui,sans-serif'; ctx.textAlign = 'center'; ctx.textBaseline = 'middle';
      D.agents.forEach(function (a) {
        if (!ok(a.x[step])) { return; }
        var x = sx(a.x[step]), y = sy(a.y[step]);
        ctx.fillStyle = agentColour(a.id); ctx.strokeStyle = '#fff'; ctx.lineWidth = 2;
        ctx.beginPath(); ctx.arc(x, y, 8, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
        ctx.fillStyle = '#fff'; ctx.fillText(String(a.id), x, y + 0.5);
      });
      ctx.textAlign = 'start'; ctx.textBaseline = 'alphabetic';
      // Head-up text.
      var ndet = 0, det0 = D.det[f] || [];
      ndet = det0.length / 5;
      var lostAll = D.lostCount[step];
      var hud = 't = ' + (step * dt).toFixed(1) + ' s   step ' + step + ' / ' + D.last +
        '   lost ' + lostAll + ' / ' + D.totalTargets + '   detections ' + ndet;
      ctx.font = '13px system-ui,sans-serif';
      var tw = ctx.measureText(hud).width;
      ctx.fillStyle = 'rgba(255,255,255,0.85)'; ctx.fillRect(6, 6, tw + 12, 22);
      ctx.fillStyle = lostAll > 0 ? '#d1242f' : '#1b1f24'; ctx.fillText(hud, 12, 22);
      drawColourBar(ctx);
      return lost;
    }

    // --- the time series: Σ tr(P) (log), altitudes, lost count.
    var sctx = ser.getContext('2d');
    function seriesBackground() {
      var c = document.createElement('canvas');
      c.width = ser.width; c.height = ser.height;
      var g = c.getContext('2d');
      g.scale(dpr, dpr);
      g.fillStyle = '#fff'; g.fillRect(0, 0, SW, SH);
      var L = 64, R = SW - 14;
      var panels = [{ top: 8, h: 105 }, { top: 136, h: 92 }, { top: 244, h: 36 }];
      plot = { L: L, R: R, panels: panels };
      var last = Math.max(1, D.last);
      function px(s) { return L + (R - L) * s / last; }
      g.font = '11px system-ui,sans-serif';
      // Panel 1: Σ tr(P), log scale.
      var tr = D.trace.filter(function (v) { return ok(v) && v > 0; });
      var lo = Math.min.apply(null, tr.length ? tr : [1]), hi = Math.max.apply(null, tr.length ? tr : [10]);
      var e0 = Math.floor(Math.log10(lo)), e1 = Math.ceil(Math.log10(hi));
      if (e1 === e0) { e1 = e0 + 1; }
      var P = panels[0];
      function py0(v) { return P.top + P.h - P.h * (Math.log10(v) - e0) / (e1 - e0); }
      frame(g, P, L, R);
      g.fillStyle = '#57606a';
      for (var e = e0; e <= e1; e++) {
        g.strokeStyle = '#eaeef2'; g.beginPath(); g.moveTo(L, py0(Math.pow(10, e))); g.lineTo(R, py0(Math.pow(10, e))); g.stroke();
        g.fillText('1e' + e, 6, py0(Math.pow(10, e)) + 4);
      }
      g.strokeStyle = '#1f6feb'; g.lineWidth = 1.5; line(g, D.trace, px, function (v) { return v > 0 ? py0(v) : null; });
      P.y = py0;
      // Panel 2: altitudes.
      P = panels[1];
      var zlo = D.alt[0], zhi = D.alt[1];
      D.agents.forEach(function (a) { a.z.forEach(function (z) { if (ok(z)) { zlo = Math.min(zlo, z); zhi = Math.max(zhi, z); } }); });
      if (zhi <= zlo) { zhi = zlo + 1; }
      var P2 = P;
      function py1(z) { return P2.top + P2.h - P2.h * (z - zlo) / (zhi - zlo); }
      frame(g, P, L, R);
      var zs = niceStep(zhi - zlo, 4);
      g.fillStyle = '#57606a';
      for (var z = Math.ceil(zlo / zs) * zs; z <= zhi; z += zs) {
        g.strokeStyle = '#eaeef2'; g.beginPath(); g.moveTo(L, py1(z)); g.lineTo(R, py1(z)); g.stroke();
        g.fillText(fmt(z) + ' m', 6, py1(z) + 4);
      }
      g.lineWidth = 1.2;
      D.agents.forEach(function (a) {
        g.strokeStyle = agentColour(a.id);
        line(g, a.z, px, function (z) { return py1(z); });
      });
      P.y = py1;
      // Panel 3: lost castaways.
      P = panels[2];
      var lmax = Math.max(1, Math.max.apply(null, D.lostCount));
      var P3 = P;
      function py2(n) { return P3.top + P3.h - P3.h * n / lmax; }
      frame(g, P, L, R);
      g.fillStyle = 'rgba(209,36,47,0.35)';
      g.beginPath(); g.moveTo(px(0), py2(0));
      D.lostCount.forEach(function (n, s) { g.lineTo(px(s), py2(n)); g.lineTo(px(s + 1 > last ? s : s + 1), py2(n)); });
      g.lineTo(px(last), py2(0)); g.closePath(); g.fill();
      g.fillStyle = '#57606a'; g.fillText(String(lmax), 6, py2(lmax) + 8); g.fillText('0', 6, py2(0));
      // Time axis.
      var ts = niceStep(last * dt, 8);
      g.fillStyle = '#57606a';
      for (var t = 0; t <= last * dt + 1e-9; t += ts) {
        g.fillText(fmt(t) + ' s', px(t / dt) - 8, SH - 2);
      }
      plot.px = px;
      return c;
    }
    function frame(g, P, L, R) {
      g.strokeStyle = '#d0d7de'; g.lineWidth = 1; g.strokeRect(L, P.top, R - L, P.h);
    }
    function line(g, vs, px, py) {
      g.beginPath();
      var pen = false;
      for (var s = 0; s < vs.length; s++) {
        var y = ok(vs[s]) ? py(vs[s]) : null;
        if (y === null || !isFinite(y)) { pen = false; continue; }
        if (pen) { g.lineTo(px(s), y); } else { g.moveTo(px(s), y); pen = true; }
      }
      g.stroke();
    }
    function drawSeries(f) {
      var step = D.frames[f];
      sctx.setTransform(dpr, 0, 0, dpr, 0, 0);
      sctx.drawImage(seriesBg, 0, 0, SW, SH);
      var x = plot.px(step);
      sctx.strokeStyle = '#1b1f24'; sctx.lineWidth = 1;
      sctx.beginPath(); sctx.moveTo(x, plot.panels[0].top); sctx.lineTo(x, plot.panels[2].top + plot.panels[2].h); sctx.stroke();
      var v = D.trace[step], P = plot.panels[0];
      if (ok(v) && v > 0) {
        sctx.fillStyle = '#1f6feb'; sctx.beginPath(); sctx.arc(x, P.y(v), 3, 0, 2 * Math.PI); sctx.fill();
      }
      // Panel titles with the values at the cursor.
      sctx.font = '11px system-ui,sans-serif';
      var titles = ['\u03A3 tr(P) over all ' + D.totalTargets + ' castaways (4\u00D74, log scale): ' + (ok(v) ? fmt(v) : '\u2013'),
        'drone altitude (line colour = drone number on the map)',
        'castaways lost: ' + D.lostCount[step] + ' of ' + D.totalTargets];
      plot.panels.forEach(function (Q, i) {
        var w = sctx.measureText(titles[i]).width;
        sctx.fillStyle = 'rgba(255,255,255,0.85)'; sctx.fillRect(plot.L + 2, Q.top + 2, w + 8, 14);
        sctx.fillStyle = i === 2 && D.lostCount[step] > 0 ? '#d1242f' : '#1b1f24';
        sctx.fillText(titles[i], plot.L + 6, Q.top + 13);
      });
      P = plot.panels[1];
      D.agents.forEach(function (a) {
        if (!ok(a.z[step])) { return; }
        sctx.fillStyle = agentColour(a.id); sctx.beginPath(); sctx.arc(x, P.y(a.z[step]), 2.5, 0, 2 * Math.PI); sctx.fill();
      });
      sctx.textAlign = 'left';
    }

    // --- state and controls.
    var cur = 0, playing = false, lastTime = null, acc = 0, playStats = null;
    function render(f) {
      cur = Math.max(0, Math.min(F - 1, f));
      drawMap(cur);
      drawSeries(cur);
      scrub.value = String(cur);
      var step = D.frames[cur];
      clock.textContent = 'step ' + step + ' / ' + D.last + ' \u00B7 t = ' + (step * dt).toFixed(1) + ' s';
    }
    function setPlaying(p) {
      playing = p && F > 1;
      playBtn.textContent = playing ? '\u23F8\uFE0E pause' : '\u25B6\uFE0E play';
      lastTime = null; acc = 0;
      if (playing) {
        if (cur >= F - 1) { show(0); }
        peers().forEach(function (p) { p.replayFollow(D.frames[cur]); });
        requestAnimationFrame(tick);
      }
    }
    function tick(now) {
      if (!playing) { return; }
      if (playStats && lastTime !== null) { playStats.gaps.push(now - lastTime); }
      if (lastTime !== null) {
        // speed × real time: one step per dt seconds at 1×.
        acc += (now - lastTime) / 1000 * Number(speedSel.value) / (dt * D.stride);
        var n = Math.floor(acc);
        if (n > 0) {
          acc -= n;
          var t0 = performance.now();
          show(cur + n);
          if (playStats) { playStats.work.push(performance.now() - t0); }
          if (cur >= F - 1) { setPlaying(false); if (playStats) { playStats.done(); } return; }
        }
      }
      lastTime = now;
      requestAnimationFrame(tick);
    }
    function frameOfStep(step) {
      var best = 0;
      for (var i = 0; i < F; i++) { if (D.frames[i] <= step) { best = i; } }
      return best;
    }
    // Replays side by side (a compare's mission view) share one cursor: a
    // frame shown in one, by any control, is shown in the others at the
    // same step; the one that plays drives, the others follow.
    var group = root.closest('.replay-sync');
    function peers() {
      if (!group) { return []; }
      return Array.prototype.filter.call(group.querySelectorAll('section.replay'), function (s) {
        return s !== root && s.replayFollow;
      });
    }
    function show(f) {
      render(f);
      var step = D.frames[cur];
      peers().forEach(function (p) { p.replayFollow(step); });
    }
    root.replayFollow = function (step) {
      if (playing) { setPlaying(false); }
      render(frameOfStep(step));
    };
    scrub.max = String(F - 1);
    scrub.addEventListener('input', function () { setPlaying(false); show(Number(scrub.value)); });
    var followBox_ = root.querySelector('.replay-follow');
    followBox_.addEventListener('change', function () { following = followBox_.checked; render(cur); });
    root.querySelector('[data-act=first]').addEventListener('click', function () { setPlaying(false); show(0); });
    root.querySelector('[data-act=back]').addEventListener('click', function () { setPlaying(false); show(cur - 1); });
    root.querySelector('[data-act=fwd]').addEventListener('click', function () { setPlaying(false); show(cur + 1); });
    playBtn.addEventListener('click', function () { setPlaying(!playing); });
    root.addEventListener('keydown', function (e) {
      if (e.target.tagName === 'SELECT') { return; }
      if (e.key === ' ') { e.preventDefault(); setPlaying(!playing); }
      else if (e.key === 'ArrowLeft') { e.preventDefault(); setPlaying(false); show(cur - 1); }
      else if (e.key === 'ArrowRight') { e.preventDefault(); setPlaying(false); show(cur + 1); }
      else if (e.key === 'Home') { e.preventDefault(); setPlaying(false); show(0); }
      else if (e.key === 'End') { e.preventDefault(); setPlaying(false); show(F - 1); }
    });
    root.tabIndex = -1;
    var dragging = false;
    function seek(e) {
      var r = ser.getBoundingClientRect();
      var s = (e.clientX - r.left - plot.L) / (plot.R - plot.L) * D.last;
      setPlaying(false);
      show(frameOfStep(Math.round(Math.max(0, Math.min(D.last, s)))));
    }
    ser.addEventListener('mousedown', function (e) { dragging = true; seek(e); });
    window.addEventListener('mousemove', function (e) { if (dragging) { seek(e); } });
    window.addEventListener('mouseup', function () { dragging = false; });
    var resizeTimer = null;
    window.addEventListener('resize', function () {
      clearTimeout(resizeTimer);
      resizeTimer = setTimeout(function () { layout(); render(cur); }, 100);
    });

    layout();
    var m = /frame=(\d+)/.exec(location.hash);
    render(m ? frameOfStep(parseInt(m[1], 10)) : 0);
    if (m && first) { root.scrollIntoView(); }
    if (/bench-play/.test(location.hash)) { if (first) { benchPlay(); } }
    else if (/bench/.test(location.hash)) { bench(); }
    root.setAttribute('data-replay-ready', '1');

    // #bench-play: plays the whole mission at the fastest speed, as a viewer
    // would, and writes the intervals between animation frames and the
    // work of each frame that drew (the map and series of this replay and of
    // any replay that follows it) into the bench element.
    function benchPlay() {
      speedSel.value = speedSel.options[speedSel.options.length - 1].value;
      playStats = { gaps: [], work: [], done: function () {
        function q(v, p) { v = v.slice().sort(function (a, b) { return a - b; }); return v[Math.min(v.length - 1, Math.floor(p * v.length))]; }
        var out = root.querySelector('.replay-bench');
        out.textContent = JSON.stringify({
          frames_drawn: playStats.work.length, speed: Number(speedSel.value),
          interval_median_ms: q(playStats.gaps, 0.5), interval_p95_ms: q(playStats.gaps, 0.95),
          work_median_ms: q(playStats.work, 0.5), work_p95_ms: q(playStats.work, 0.95),
          followers: peers().length, page_chars: document.documentElement.outerHTML.length
        });
        out.hidden = false;
        playStats = null;
      } };
      show(0);
      setPlaying(true);
    }

    // #bench: draw every frame twice (the first pass warms up); each draw is
    // flushed by reading one pixel back, so the time includes rasterisation.
    function bench() {
      var times = [];
      for (var pass = 0; pass < 2; pass++) {
        for (var f = 0; f < F; f++) {
          var t0 = performance.now();
          render(f);
          ctx.getImageData(0, 0, 1, 1); sctx.getImageData(0, 0, 1, 1);
          if (pass === 1) { times.push(performance.now() - t0); }
        }
      }
      times.sort(function (a, b) { return a - b; });
      function q(p) { return times[Math.min(times.length - 1, Math.floor(p * times.length))]; }
      var out = root.querySelector('.replay-bench');
      out.textContent = JSON.stringify({
        frames: times.length, median_ms: q(0.5), p95_ms: q(0.95), max_ms: times[times.length - 1],
        map_px: [map.width, map.height], series_px: [ser.width, ser.height],
        page_chars: document.documentElement.outerHTML.length
      });
      out.hidden = false;
    }
  }
})();
