(function () {
  'use strict';
  const FIG = JSON.parse(document.getElementById('sweep-figures').textContent);
  const CFG = {displaylogo: false, responsive: true};
  const plots = [];
  function draw(id, f) {
    const el = document.getElementById(id);
    if (el && f) plots.push(Plotly.newPlot(el, f.data, f.layout, CFG).then(() => { el.dataset.drawn = '1'; }));
  }
  FIG.fronts.forEach((f, i) => {
    draw('front-' + i, f);
    const el = document.getElementById('front-' + i);
    if (el) el.on('plotly_click', ev => {          // a point → its height's design file and report
      const p = ev.points && ev.points[0];
      if (!p || p.customdata == null) return;
      const file = String(p.customdata), dir = file.split('/')[0];
      const said = document.getElementById('front-link');
      said.innerHTML = '';
      [[file, file], [dir + '/report.html', dir + '/report.html']].forEach(([href, text], k) => {
        if (k) said.append(', ');
        const a = document.createElement('a'); a.href = href; a.textContent = text; said.append(a);
      });
      document.body.dataset.frontLink = file;
    });
  });
  draw('size-chart', FIG.sizes);
  draw('fixed-fails', FIG.fails);
  draw('fixed-curves', FIG.curves);
  Promise.all(plots).then(() => { document.body.dataset.ready = '1'; });
})();
