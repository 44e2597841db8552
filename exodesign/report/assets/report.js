(async function () {
  'use strict';
  performance.mark('exo-start');
  const [D, FIG] = await Promise.all([exoUnpack('exo-data'), exoUnpack('exo-figures')]);
  window.EXO = {D: D, FIG: FIG};
  performance.mark('exo-parsed');
  const CFG = {displaylogo: false, responsive: true};
  const body = document.body;
  let selected = [], gait = D.gaits[0], frame = 0, playing = true, shift = false, last = 0;
  window.addEventListener('keydown', e => { if (e.key === 'Shift') shift = true; });
  window.addEventListener('keyup', e => { if (e.key === 'Shift') shift = false; });

  // ---- overview plots: fronts, 3-D, parallel coordinates (WebGL ones drawn when scrolled into view), hypervolume
  function drawn(gd) { gd.dataset.drawn = '1'; }
  function whenVisible(el, fn) {
    el.innerHTML = '<p class="note">drawing when shown…</p>';
    const io = new IntersectionObserver((es, o) => {
      if (es.some(e => e.isIntersecting)) { o.disconnect(); el.innerHTML = ''; fn(); }
    }, {rootMargin: '150px'});
    io.observe(el);
  }
  const PICK_PX = 14;           // a click within this many pixels of a design selects it, whatever lies on top
  const fronts = [];
  let whole = false;
  function nearestDesign(f, ev) {   // the design marker nearest the click (2-D), or the point clicked (3-D)
    const p = ev.points && ev.points[0];
    const own = p && p.customdata != null ? String(p.customdata) : null;
    if (f.three || !ev.event) return own;
    const L = f.gd._fullLayout, r = f.gd.getBoundingClientRect();
    const mx = ev.event.clientX - r.left - L._size.l, my = ev.event.clientY - r.top - L._size.t;
    let best = null, bd = PICK_PX;
    f.gd.data.forEach(t => {
      if (!t.customdata || t.visible === false || t.name === 'selected') return;
      t.x.forEach((x, i) => {
        const d = Math.hypot(L.xaxis.l2p(x) - mx, L.yaxis.l2p(t.y[i]) - my);
        if (d <= bd) { bd = d; best = String(t.customdata[i]); }
      });
    });
    return best !== null ? best : own;
  }
  function applyRange(f) {
    if (!f.ready) return;
    const R = f.ranges[whole ? 'whole' : 'zoom'];
    if (!R || R.some(r => !r)) return;
    if (f.three) Plotly.relayout(f.gd, {'scene.xaxis.range': R[0], 'scene.yaxis.range': R[1], 'scene.zaxis.range': R[2]});
    else Plotly.relayout(f.gd, {'xaxis.range': R[0], 'yaxis.range': R[1]});
  }
  function front(gd, fig) {
    const f = {gd: gd, dims: fig.dims, three: gd.id === 'front-3d', ranges: fig.ranges, ready: false};
    fronts.push(f);
    Plotly.newPlot(gd, fig.data, fig.layout, CFG).then(() => {   // restyled only once drawn
      f.ready = true;
      if (!others.checked) Plotly.restyle(gd, {visible: false}, [0, 1]);
      if (whole) applyRange(f);
      mark(f); brushFront(f); drawn(gd);
    });
    gd.on('plotly_click', ev => {
      const key = nearestDesign(f, ev), p = ev.points && ev.points[0];
      if (key !== null) select(key, shift || (ev.event && ev.event.shiftKey));
      const said = document.getElementById('no-views');
      said.textContent = key !== null && !(key in D.designs)
        ? 'trial ' + key + ': its views are not embedded (see above); its file: designs/both_' + key + '.yaml'
        : key === null && p ? 'trial ' + p.text + ' is not a design of the Pareto set (dominated or infeasible)' : '';
    });
  }
  FIG.fronts.forEach((f, i) => front(document.getElementById('front-' + i), f));
  const g3 = document.getElementById('front-3d');
  if (FIG.three) whenVisible(g3, () => front(g3, FIG.three)); else g3.remove();
  performance.mark('exo-fronts');
  const zoomBtn = document.getElementById('zoom-toggle');
  body.dataset.frontView = 'zoom';
  zoomBtn.addEventListener('click', () => {
    whole = !whole;
    body.dataset.frontView = whole ? 'whole' : 'zoom';
    zoomBtn.textContent = whole ? 'zoom to the Pareto set' : 'show the whole range';
    document.getElementById('zoom-said').textContent = whole ? 'the whole range of the feasible trials'
      : 'zoomed to the Pareto set and the markers';
    fronts.forEach(applyRange);
  });

  // ---- parallel coordinates: axis groups, brushes that filter the table and the fronts
  const PC = FIG.parcoords, pc = document.getElementById('parcoords'), brush = {};
  let pcDims = PC.groups[0][1], pass = null;
  function inRange(v, cr) { const rs = Array.isArray(cr[0]) ? cr : [cr]; return rs.some(r => v >= r[0] && v <= r[1]); }
  function pcPlot() {
    const base = PC.data[0];
    const dims = pcDims.map(i => Object.assign({}, base.dimensions[i], brush[i] ? {constraintrange: brush[i]} : {}));
    return Plotly.react(pc, [Object.assign({}, base, {dimensions: dims})], PC.layout, CFG).then(() => drawn(pc));
  }
  function readBrushes() {
    const dims = pc.data && pc.data[0].dimensions;
    if (!dims) return;
    pcDims.forEach((i, j) => {
      const cr = dims[j].constraintrange;
      if (cr && cr.length) brush[i] = cr; else delete brush[i];
    });
    applyBrush();
  }
  function applyBrush() {
    const keys = Object.keys(brush);
    pass = keys.length ? new Set() : null;
    if (pass) PC.trials.forEach((n, line) => {
      if (keys.every(i => inRange(PC.data[0].dimensions[i].values[line], brush[i]))) pass.add(String(n));
    });
    let shown = 0;
    rows.forEach(tr => {
      const out = pass !== null && !pass.has(tr.dataset.trial);
      tr.classList.toggle('brushed-out', out); if (!out) shown++;
    });
    body.dataset.brushed = pass === null ? '' : String(shown);
    document.getElementById('brush-said').textContent = pass === null ? '' :
      shown + ' of ' + rows.length + ' designs of the table and ' + pass.size + ' of ' + PC.trials.length +
      ' drawn trials inside the brushes';
    fronts.forEach(brushFront);
  }
  function brushFront(f) {          // 2-D fronts: the Pareto points outside the brushes faded
    if (!f.ready || f.three || (pass === null && !f.brushed)) return;
    // every point selected when the brushes are cleared (selectedpoints null breaks plotly's later autorange)
    const t = f.gd.data[2], idx = t.text.map((n, i) => pass === null || pass.has(n) ? i : -1).filter(i => i >= 0);
    f.brushed = pass !== null;
    Plotly.restyle(f.gd, {selectedpoints: [idx], 'unselected.marker.opacity': 0.12}, [2]);
  }
  function pcShow() {
    pcPlot().then(() => { if (!pc.dataset.listening) { pc.on('plotly_restyle', readBrushes); pc.dataset.listening = '1'; } });
  }
  whenVisible(pc, pcShow);
  document.getElementById('pc-group').addEventListener('change', e => {
    pcDims = PC.groups[+e.target.value][1];
    if (pc.dataset.drawn) pcShow();
  });
  document.getElementById('pc-clear').addEventListener('click', () => {
    Object.keys(brush).forEach(k => delete brush[k]);
    applyBrush(); if (pc.dataset.drawn) pcShow();
  });
  const sv = document.getElementById('sensitivity-plot');
  if (sv && FIG.sensitivity) whenVisible(sv, () => Plotly.newPlot(sv, FIG.sensitivity.data, FIG.sensitivity.layout, CFG).then(() => drawn(sv)));
  const hv = document.getElementById('hypervolume');
  Plotly.newPlot(hv, FIG.hypervolume.data, FIG.hypervolume.layout, CFG).then(() => drawn(hv));
  performance.mark('exo-overview');
  const others = document.getElementById('show-others');
  others.addEventListener('change', () => fronts.forEach(f => { if (f.ready) Plotly.restyle(f.gd, {visible: others.checked}, [0, 1]); }));
  const rows = Array.from(document.querySelectorAll('#pareto-table tbody tr'));
  rows.forEach(tr => tr.addEventListener('click', e => select(tr.dataset.key, e.shiftKey)));
  document.querySelectorAll('input[name=gait]').forEach(r => r.addEventListener('change', e => {
    gait = e.target.value; frame = 0; draw();
  }));
  const play = document.getElementById('play');
  play.addEventListener('click', () => { playing = !playing; play.textContent = playing ? 'pause' : 'play'; });

  // ---- selection
  function mark(f) {          // the selected designs' points: circles (2-D, cheap to redraw) or the last trace (3-D)
    if (!f || !f.ready) return;
    const at = selected.map(k => f.dims.map(o => D.designs[k].front[D.objectives.indexOf(o)]));
    if (f.three) {
      Plotly.restyle(f.gd, {x: [at.map(p => p[0])], y: [at.map(p => p[1])], z: [at.map(p => p[2])],
        'marker.color': [selected.map((k, i) => D.slot_colors[i])]}, [f.gd.data.length - 1]);
    } else {
      Plotly.relayout(f.gd, {shapes: at.map((p, i) => ({type: 'circle', xref: 'x', yref: 'y', xsizemode: 'pixel',
        ysizemode: 'pixel', xanchor: p[0], yanchor: p[1], x0: -13, x1: 13, y0: -13, y1: 13, name: selected[i],
        line: {color: D.slot_colors[i], width: 3}}))});
    }
  }
  function select(key, add) {
    if (!(key in D.designs)) return;
    if (!add) selected = [key];
    else if (selected.includes(key)) { if (selected.length > 1) selected = selected.filter(k => k !== key); }
    else { selected.push(key); if (selected.length > 3) selected.splice(1, 1); }
    const v = D.designs[selected[0]];
    body.dataset.selectedTrial = v.trial;
    body.dataset.selectedDesign = v.key;
    body.dataset.compare = selected.join(',');
    rows.forEach(tr => {
      const i = selected.indexOf(tr.dataset.key);
      tr.classList.toggle('selected', i === 0);
      tr.classList.toggle('compared', i > 0);
    });
    fronts.forEach(mark);
    renderCompare();
    renderColumns();
  }

  // ---- the selected designs in one aligned table, beside the fronts
  function esc(t) { return String(t).replace(/&/g, '&amp;').replace(/</g, '&lt;'); }
  function renderCompare() {
    const ds = selected.map(k => D.designs[k]);
    const fit = c => c[0] + ' / ' + c[1];
    const pts = x => x === null || x === undefined ? '–' : x.toFixed(2);
    const lines = [['file in designs/', ds.map(v => '<code>' + esc(v.file.replace(/^designs\//, '')) + '</code>')],
      ['heights [cm]', ds.map(v => v.height_range_cm ? v.height_range_cm[0] + '–' + v.height_range_cm[1] : 'all')]];
    D.objective_labels.forEach((l, j) => lines.push([l, ds.map(v => v.objective_text[j])]));
    lines.push(['Σ rest length [mm]', ds.map(v => v.rest_sum_mm.toFixed(0))]);
    lines.push(['searched wearers fitted', ds.map(v => fit(v.fit_counts.searched))]);
    lines.push(['held-out wearers fitted', ds.map(v => v.fit_counts.held_out[1] ? fit(v.fit_counts.held_out) : '–')]);
    lines.push(['smallest contraction margin [points]', ds.map(v => pts(v.min_margin[0] === null ? null : 100 * v.min_margin[0]))]);
    lines.push(['smallest stretch margin [points]', ds.map(v => pts(v.min_margin[1] === null ? null : 100 * v.min_margin[1]))]);
    D.muscles.forEach((m, i) => lines.push([m.replace('_', ' ') + ' margin, contraction / stretch [points]',
      ds.map(v => v.margins_pts[i] ? pts(v.margins_pts[i][0]) + ' / ' + pts(v.margins_pts[i][1]) : '–')]));
    const head = '<tr><th></th>' + ds.map((v, i) => '<th style="border-top:4px solid ' + D.slot_colors[i] + '">' +
      esc(v.short) + '</th>').join('') + '</tr>';
    document.getElementById('compare-table').innerHTML = '<table id="compare-grid" data-keys="' + selected.join(',') +
      '"><colgroup><col class="what">' + ds.map(() => '<col>').join('') + '</colgroup><thead>' + head + '</thead><tbody>' +
      lines.map(([k, vals]) => '<tr><th>' + esc(k) + '</th>' + vals.map(x => '<td>' + x + '</td>').join('') + '</tr>').join('') +
      '</tbody></table>';
  }

  // ---- the selected designs, side by side
  function curveFigure(v, q) {
    const data = [], layout = {height: 560, template: 'plotly_white', showlegend: false, hovermode: 'closest',
      margin: {l: 55, r: 10, t: 28, b: 40}, grid: {rows: 3, columns: 2, pattern: 'independent'}, annotations: []};
    D.muscles.forEach((m, i) => {
      const ax = i === 0 ? '' : String(i + 1), col = D.muscle_colors[i];
      D.gaits.forEach((g, gi) => {
        const c = v.curves[g][q], x = D.phase[g], dash = gi === 0 ? 'solid' : 'dash';
        data.push({x: x.concat(x.slice().reverse()), y: c.high[i].concat(c.low[i].slice().reverse()), fill: 'toself',
          fillcolor: col + (gi === 0 ? '30' : '18'), line: {width: 0}, hoverinfo: 'skip', xaxis: 'x' + ax, yaxis: 'y' + ax,
          name: g + ' 10–90 %'});
        data.push({x: x, y: c.mean[i], line: {color: col, dash: dash, width: 2}, xaxis: 'x' + ax, yaxis: 'y' + ax,
          name: g + ' mean (' + v.curves[g].n + ' wearers)', meta: v.key});
        const w = v.curves[g].worst;
        if (q === 'eps' && w) [['contraction', 'most contracted'], ['stretch', 'most stretched']].forEach(([k, what]) => {
          data.push({x: x, y: w[k][i], line: {color: '#222', dash: gi === 0 ? 'dot' : 'dashdot', width: 1.2},
            xaxis: 'x' + ax, yaxis: 'y' + ax, name: g + ', ' + what + ' wearer: ' + w[k + '_subject'][i],
            hovertemplate: '%{y} % at %{x} %<extra>' + g + ', ' + what + ': ' + w[k + '_subject'][i] + '</extra>', worst: k});
        });
      });
      if (q === 'eps') {        // ε = −max contraction and +max stretch; dotted: less the study's margins
        [['McKibben limits', 'contraction', 'stretch', 'solid'],
         ['limits less the margins', 'sizing_contraction', 'sizing_stretch', 'dot']].forEach(([name, k, s, dash]) => {
          const lo = -v.limits[k][i], hi = v.limits[s][i];
          data.push({x: [0, 100, null, 0, 100], y: [lo, lo, null, hi, hi], mode: 'lines', name: name,
            line: {color: '#c62828', dash: dash, width: 1.2}, xaxis: 'x' + ax, yaxis: 'y' + ax,
            hovertemplate: name + ' %{y} %<extra></extra>'});
        });
      }
      layout['xaxis' + ax] = {range: [0, 100], title: {text: i >= 4 ? 'gait cycle [%]' : ''}};
      layout['yaxis' + ax] = {title: {text: q === 'eps' ? 'ε [%]' : 'dl/dt [m/s]', font: {size: 10}}};
      layout.annotations.push({text: (i + 1) + ' ' + m.replace('_', ' '), xref: 'x' + ax + ' domain', yref: 'y' + ax + ' domain',
        x: 0, y: 1.14, showarrow: false, xanchor: 'left', font: {size: 13, color: col}});
    });
    return {data: data, layout: layout};
  }

  function column(key) {
    const v = D.designs[key], el = document.createElement('div');
    el.className = 'col'; el.dataset.key = key;
    const rng = v.height_range_cm ? ', wearers ' + v.height_range_cm[0] + '–' + v.height_range_cm[1] + ' cm' : '';
    el.innerHTML = '<button class="close" title="remove">×</button>' +
      '<h3>' + v.label + rng + '</h3><p>Export it (MuJoCo MJCF; <code>--format osim</code> with the engines extra):</p>' +
      '<code class="cmd export-cmd">' + v.export.replace(/&/g, '&amp;').replace(/</g, '&lt;') + '</code>' +
      '<h4>Leg and exoskeleton, mean cycle at ' + D.height_cm + ' cm</h4>' +
      '<canvas class="stick" width="420" height="460"></canvas><div class="eps-now"></div>' +
      '<p class="note">muscle (thick) coloured by |ε| / its limit: <span class="legend-bar"></span> 0 → 100 %+; ' +
      'tendon thin; dots: attachment and via points.</p>' +
      '<p class="note">muscles: ' + D.muscles.map((m, i) => (i + 1) + ' ' + m.replace('_', ' ')).join(', ') + '</p>' +
      '<h4>Length change ε with the McKibben limits (solid red; dotted: less the study margins); mean, 10–90 % band ' +
      'and, black, the wearers who contract and stretch each muscle most (its margin)</h4>' +
      '<div class="plot curves-eps"></div><h4>Velocity of length change (walking solid, running dashed; ' +
      'mean and 10–90 % band)</h4><div class="plot curves-vel"></div>' +
      '<h4>Margins per muscle</h4><div class="scroll-x">' + v.margins_html + '</div><h4>Fit per wearer</h4>' + v.fit_html;
    el.querySelector('.close').addEventListener('click', () => select(key, true));
    return el;
  }
  function renderColumns() {      // one column per selected design; a column already shown is kept
    const cols = document.getElementById('columns'), have = {};
    cols.querySelectorAll('.col').forEach(el => { have[el.dataset.key] = el; });
    Object.keys(have).filter(k => !selected.includes(k)).forEach(k => {
      have[k].querySelectorAll('.js-plotly-plot').forEach(gd => Plotly.purge(gd)); have[k].remove();
    });
    cols.style.gridTemplateColumns = 'repeat(' + Math.max(selected.length, 1) + ', minmax(0, 1fr))';
    const laid = [];
    selected.forEach((key, slot) => {
      let el = have[key];
      const fresh = !el;
      if (fresh) el = column(key);
      cols.appendChild(el);                    // in selection order
      el.style.borderTopColor = D.slot_colors[slot];
      el.querySelector('.close').style.display = selected.length > 1 ? '' : 'none';
      if (fresh) {
        const v = D.designs[key], ce = curveFigure(v, 'eps'), cv = curveFigure(v, 'vel');
        laid.push(Plotly.newPlot(el.querySelector('.curves-eps'), ce.data, ce.layout, CFG));
        laid.push(Plotly.newPlot(el.querySelector('.curves-vel'), cv.data, cv.layout, CFG));
      } else {
        laid.push(Plotly.Plots.resize(el.querySelector('.curves-eps')));
        laid.push(Plotly.Plots.resize(el.querySelector('.curves-vel')));
      }
    });
    const shown = selected.join(',');
    body.dataset.columnsLaid = '';
    Promise.all(laid).then(() => { if (selected.join(',') === shown) body.dataset.columnsLaid = shown; });
    draw();
  }

  // ---- the stick figures: one clock for every column
  // a path [n][2] split into the muscle (from the origin) and the tendon (its last t mm), as
  // exodesign.optimize.views.split_path
  function splitPath(xy, t) {
    const cum = [0];
    for (let i = 1; i < xy.length; i++) cum.push(cum[i - 1] + Math.hypot(xy[i][0] - xy[i - 1][0], xy[i][1] - xy[i - 1][1]));
    const cut = Math.max(cum[cum.length - 1] - Math.max(t, 0), 0);
    let k = 0;
    while (k + 1 < cum.length && cum[k + 1] <= cut) k++;
    k = Math.min(k, xy.length - 2);
    const f = cum[k + 1] > cum[k] ? (cut - cum[k]) / (cum[k + 1] - cum[k]) : 0;
    const p = [xy[k][0] + f * (xy[k + 1][0] - xy[k][0]), xy[k][1] + f * (xy[k + 1][1] - xy[k][1])];
    return [xy.slice(0, k + 1).concat([p]), [p].concat(xy.slice(k + 1))];
  }
  function color(eps, kmax, smax) {
    const r = Math.min(eps < 0 ? -eps / kmax : eps / smax, 1);
    const a = [44, 160, 44], b = [230, 199, 0], c = [214, 39, 40];
    const [p, q, t] = r < 0.75 ? [a, b, r / 0.75] : [b, c, (r - 0.75) / 0.25];
    return 'rgb(' + p.map((u, i) => Math.round(u + (q[i] - u) * t)).join(',') + ')';
  }
  function draw() {
    const B = D.stick_bounds, F = D.frame_phase[gait].length;
    document.querySelectorAll('#columns .col').forEach(el => {
      const v = D.designs[el.dataset.key], s = v.stick[gait], cv = el.querySelector('canvas');
      const ctx = cv.getContext('2d'), W = cv.width, H = cv.height;
      const k = Math.min(W / (B[1] - B[0]), H / (B[3] - B[2]));
      const X = p => (p[0] - B[0]) * k, Z = p => H - (p[1] - B[2]) * k;
      const line = (pts, w, c) => { ctx.beginPath(); ctx.lineWidth = w; ctx.strokeStyle = c;
        pts.forEach((p, i) => i ? ctx.lineTo(X(p), Z(p)) : ctx.moveTo(X(p), Z(p))); ctx.stroke(); };
      const dot = (p, r, fill, stroke) => { ctx.beginPath(); ctx.arc(X(p), Z(p), r, 0, 7); ctx.fillStyle = fill;
        ctx.fill(); if (stroke) { ctx.strokeStyle = stroke; ctx.lineWidth = 1; ctx.stroke(); } };
      const L = D.legs[gait];
      ctx.clearRect(0, 0, W, H); ctx.lineCap = 'round';
      line([s.pelvis[frame][0], L.hip[frame], s.pelvis[frame][1]], 3, '#777');
      line([L.hip[frame], L.knee[frame], L.ankle[frame]], 6, '#333');
      line([L.ankle[frame], L.heel[frame], L.toe[frame], L.ankle[frame]], 3, '#333');
      const eps = s.eps[frame];
      for (let m = 0; m < 6; m++) {
        const [mu, te] = splitPath(s.points[frame][m], s.tendon_mm[m]);
        line(mu, 6, color(eps[m], v.limits.contraction[m], v.limits.stretch[m]));
        line(te, 1.2, '#222');
        s.points[frame][m].forEach(p => dot(p, 2.5, D.muscle_colors[m]));
      }
      [L.hip, L.knee, L.ankle].forEach(j => dot(j[frame], 4.5, '#fff', '#333'));
      ctx.font = 'bold 13px sans-serif';
      for (let m = 0; m < 6; m++) {            // each muscle's number beside the middle of its path
        const pts = s.points[frame][m], mid = pts[Math.floor((pts.length - 1) / 2)], nxt = pts[Math.floor((pts.length - 1) / 2) + 1] || mid;
        const px = (mid[0] + nxt[0]) / 2, pz = (mid[1] + nxt[1]) / 2;
        ctx.fillStyle = D.muscle_colors[m]; ctx.fillText(String(m + 1), X([px, pz]) + 7, Z([px, pz]) + 4);
      }
      const x0 = 10, y0 = H - 14, bar = 100 * k;    // a 100 mm scale bar
      ctx.strokeStyle = '#333'; ctx.lineWidth = 2; ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x0 + bar, y0);
      ctx.moveTo(x0, y0 - 4); ctx.lineTo(x0, y0 + 4); ctx.moveTo(x0 + bar, y0 - 4); ctx.lineTo(x0 + bar, y0 + 4); ctx.stroke();
      ctx.fillStyle = '#333'; ctx.font = '12px sans-serif'; ctx.fillText('100 mm', x0 + bar + 6, y0 + 4);
      ctx.font = '13px sans-serif';
      const a = D.angles_deg[gait][frame];
      ctx.fillText(gait + ' ' + D.frame_phase[gait][frame].toFixed(0) + ' % — hip ' + a[0].toFixed(0) + '°, knee ' +
        a[1].toFixed(0) + '°, ankle ' + a[2].toFixed(0) + '°', 8, 18);
      cv.dataset.trial = v.trial; cv.dataset.frame = frame; cv.dataset.gait = gait;
      el.querySelector('.eps-now').textContent = 'ε now [%]: ' + D.muscles.map((m, i) => (i + 1) + ' ' + eps[i].toFixed(1) +
        ' (' + (-v.limits.contraction[i]) + '…' + v.limits.stretch[i] + ')').join(', ');
    });
    document.getElementById('phase-readout').textContent = gait + ' ' + D.frame_phase[gait][frame].toFixed(0) + ' % of the cycle';
  }
  function tick(t) {
    if (playing && t - last > 40 && selected.length) {
      last = t; frame = (frame + 1) % D.frame_phase[gait].length; draw();
    }
    requestAnimationFrame(tick);
  }
  if (D.initial !== null) select(D.initial, false);
  requestAnimationFrame(tick);
  performance.mark('exo-ready');
  body.dataset.ready = '1';
})();
