// SPDX-License-Identifier: BSD-3-Clause
// Interactive charts of the report pages (uPlot, served by the service): drag to zoom, double-click to reset,
// hover for values. Each element with a data-chart attribute holds its spec; the static plots stay for JS off.
(function () {
  "use strict";
  var palette = ["#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2", "#7f7f7f"];

  function options(spec, names, width, points) {
    var series = [{ label: spec.xlabel || "x" }];
    names.forEach(function (n, i) {
      var s = { label: n, stroke: palette[i % palette.length], width: 1.5 };
      if (points) {
        s.paths = function () { return null; };
        s.points = { show: true, size: 4, fill: palette[i % palette.length] };
      }
      series.push(s);
    });
    return {
      title: spec.title || "",
      width: width,
      height: spec.height || 300,
      scales: { x: { time: false } },
      series: series,
      axes: [{ label: spec.xlabel || "" }, { label: spec.ylabel || "" }],
      cursor: { drag: { x: true, y: points } },
    };
  }

  function done(el, chart) {
    el.dataset.drawn = "1";
    el.classList.add("drawn");
    return chart;
  }

  function timeseries(el, spec, body) {
    var names = Object.keys(body.channels);
    var data = [body.time].concat(names.map(function (n) { return body.channels[n]; }));
    var unit = body.units || {};
    spec.xlabel = spec.xlabel || "time [" + (unit.time || "s") + "]";
    return done(el, new uPlot(options(spec, names, el.clientWidth || 800, false), data, el));
  }

  function pulse(el, spec, body) {
    var names = Object.keys(body.acceleration);
    var t = body.time[names[0]];
    var same = names.filter(function (n) { return body.time[n].length === t.length; });
    var data = [t].concat(same.map(function (n) { return body.acceleration[n]; }));
    return done(el, new uPlot(options(spec, same, el.clientWidth || 800, false), data, el));
  }

  function overlay(el, spec, bodies) {
    var tables = bodies.map(function (b) { return [b.time, b.channels[spec.channel]]; });
    var data = uPlot.join(tables);
    return done(el, new uPlot(options(spec, spec.labels, el.clientWidth || 800, false), data, el));
  }

  function scatter(el, spec) {
    var order = spec.x.map(function (_, i) { return i; }).sort(function (a, b) { return spec.x[a] - spec.x[b]; });
    var data = [order.map(function (i) { return spec.x[i]; }), order.map(function (i) { return spec.y[i]; })];
    return done(el, new uPlot(options(spec, [spec.ylabel || "y"], el.clientWidth || 800, true), data, el));
  }

  function get(url) {
    return fetch(url, { headers: { Accept: "application/json" } }).then(function (r) {
      if (!r.ok) { throw new Error(url + ": " + r.status); }
      return r.json();
    });
  }

  function draw(el) {
    var spec = JSON.parse(el.dataset.chart);
    el.textContent = "";
    if (spec.kind === "scatter") { return Promise.resolve(scatter(el, spec)); }
    if (spec.kind === "overlay") {
      return Promise.all(spec.srcs.map(get)).then(function (b) { return overlay(el, spec, b); });
    }
    return get(spec.src).then(function (b) { return spec.kind === "pulse" ? pulse(el, spec, b) : timeseries(el, spec, b); });
  }

  document.querySelectorAll("[data-chart]").forEach(function (el) {
    draw(el).catch(function (e) { el.dataset.error = String(e); el.textContent = "chart unavailable: " + e; });
  });
})();
