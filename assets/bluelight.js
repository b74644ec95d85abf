/* Bluelight dashboard: the replay clock and the map's markers, run in the browser (no server round trip). */
(function () {
  "use strict";
  var SPEEDS = [1, 10, 60, 600, 3600];
  /* The timeline follows the clock to the minute; a move of the timeline by more than this is the user's jump. */
  var JUMP_SLACK_S = 90;
  var noUpdate = function () { return window.dash_clientside.no_update; };

  /* First index whose time is > t (times in call order). */
  function upperBound(times, t) {
    var lo = 0, hi = times.length;
    while (lo < hi) {
      var mid = (lo + hi) >> 1;
      if (times[mid] <= t) { lo = mid + 1; } else { hi = mid; }
    }
    return lo;
  }

  /* The day's calls (columns, from the server) as GeoJSON points, made once per day and kept. */
  var made = { day: null, features: [] };
  function features(day, ready) {
    if (made.day !== day) {
      made = { day: day, features: day.id.map(function (id, k) {
        return { type: "Feature", geometry: { type: "Point", coordinates: [day.lon[k], day.lat[k]] },
                 properties: { id: id, t: day.t[k], cat: day.cat[k], colour: day.colour[day.cat[k]] || "#555",
                               ready: false, tooltip: "" } };
      }) };
    }
    made.features.forEach(function (f, k) {
      var p = f.properties;
      p.ready = !!(ready && ready[k]);
      p.base = p.id + " · " + p.cat + " · " + day.local[k] + (p.ready ? "" : " · pending");
      p.tooltip = p.base;
      p.waiting = false;
    });
    return made.features;
  }

  function london(t) {
    return new Date(t * 1000).toLocaleTimeString("en-GB", { timeZone: "Europe/London", hour12: false });
  }

  /* What called a callback: every trigger, as a busy browser merges several changes into one call. */
  function triggers() { return window.dash_clientside.callback_context.triggered || []; }
  function source(trigger) { return trigger.prop_id.slice(0, trigger.prop_id.lastIndexOf(".")); }

  var shown = { day: null, count: -1, ready: null, sent: -1 };

  /* The record's first dispatches in time order (made once per day): how many calls were sent by t. */
  var sentOrder = { day: null, times: [] };
  function sentBy(day, t) {
    if (sentOrder.day !== day) {
      sentOrder = { day: day, times: (day.sent || []).filter(function (s) { return s !== null; })
                                                     .sort(function (a, b) { return a - b; }) };
    }
    return upperBound(sentOrder.times, t);
  }

  /* A call is waiting (on the stack) at t: answered, and the record had not yet sent it a vehicle. */
  function markWaiting(all, day, t) {
    var waiting = 0;
    all.forEach(function (f, k) {
      var s = day.sent ? day.sent[k] : null;
      var p = f.properties;
      p.waiting = s !== null && s > t;
      p.tooltip = p.base + (p.waiting ? " · waiting for a vehicle" : "");
      if (p.waiting) { waiting += 1; }
    });
    return waiting;
  }

  window.dash_clientside = Object.assign({}, window.dash_clientside, {
    bluelight: {
      /* The simulated clock: {t (epoch s), playing, speed, wall (ms of the last tick), day, and the clicks
         of play and step counted so far}. A busy browser merges a tick and clicks into one call (several
         triggers at once), so clicks are counted from n_clicks, not read from the first trigger: none is lost. */
      clock: function (_tick, play, step, speedIndex, run, jump, clock, dayCalls) {
        var c = Object.assign({ t: null, playing: false, speed: 600, wall: null }, clock || {});
        var label = function (x) { return x.playing ? "❚❚ Pause" : "▶ Play"; };
        var now = Date.now();
        play = play || 0;
        step = step || 0;
        if (!run) { return [noUpdate(), noUpdate()]; }
        var newRun = triggers().some(function (t) { return source(t) === "replay-run"; });
        if (newRun || c.t === null || c.day !== run.day) {
          c = { t: run.start, playing: false, speed: SPEEDS[speedIndex] || 600, wall: null, day: run.day,
                play: play, step: step };
          return [c, label(c)];
        }
        var before = JSON.stringify(c), wasPlaying = c.playing;
        if (c.playing) {  /* the time played until now, at the speed it was played at */
          c.t = Math.min(run.end, c.t + c.speed * (now - (c.wall || now)) / 1000);
          c.wall = now;
        }
        c.speed = SPEEDS[speedIndex] || c.speed;
        var jumped = triggers().some(function (t) { return source(t) === "replay-jump"; });
        if (jumped && typeof jump === "number" && Math.abs(jump - c.t) > JUMP_SLACK_S) {
          c.t = Math.max(run.start, Math.min(run.end, jump));  /* the timeline dragged: the clock goes there */
        }
        if ((play - (c.play || 0)) % 2 === 1) { c.playing = !c.playing; c.wall = now; }
        var times = (dayCalls && dayCalls.t) || [];
        for (var n = step - (c.step || 0); n > 0; n -= 1) {
          var k = upperBound(times, c.t);
          if (k < times.length) { c.t = times[k]; }
        }
        c.play = play;
        c.step = step;
        if (c.t >= run.end) { c.t = run.end; c.playing = false; }
        if (JSON.stringify(c) === before) { return [noUpdate(), noUpdate()]; }
        return [c, c.playing !== wasPlaying ? label(c) : noUpdate()];
      },
      /* The replay's day, area and selected call as the URL's query (?date=&area=&call=): a view to share. */
      shareView: function (day, area, call) {
        var q = new URLSearchParams();
        if (day) { q.set("date", String(day).slice(0, 10)); }
        if (area) { q.set("area", area); }
        if (day && typeof call === "string" && call) { q.set("call", call); }
        var search = q.toString() ? "?" + q.toString() : "";
        return search === window.location.search ? noUpdate() : search;
      },
      /* A call clicked on the map (a point: a cluster zooms in instead) or in the list (not a redraw of
         it); of several at once, the last. */
      selectCall: function (feature) {
        var chosen = noUpdate();
        triggers().forEach(function (t) {
          if (source(t) === "replay-calls-layer") {
            var p = (feature && feature.properties) || {};
            if (p.id && !p.cluster) { chosen = p.id; }
          } else if (t.value) {
            chosen = JSON.parse(source(t)).index;
          }
        });
        return chosen;
      },
      /* The calls the clock has passed; the layer is redrawn only when that set or their readiness changes. */
      visibleCalls: function (clock, dayCalls, ready) {
        if (!dayCalls || !clock || clock.t === null) {
          shown = { day: null, count: -1, ready: null, sent: -1 };
          return [{ type: "FeatureCollection", features: [] }, "--:--:--", noUpdate()];
        }
        var minute = Math.floor(clock.t / 60) * 60;  /* the timeline follows the clock */
        var count = upperBound(dayCalls.t, clock.t);
        var sent = sentBy(dayCalls, clock.t);
        if (shown.day === dayCalls && shown.count === count && shown.ready === ready && shown.sent === sent) {
          return [noUpdate(), shown.text, minute];
        }
        var all = (shown.day === dayCalls && shown.ready === ready) ? made.features : features(dayCalls, ready);
        var passed = all.slice(0, count);
        var waiting = markWaiting(passed, dayCalls, clock.t);
        var text = london(clock.t) + " · " + count.toLocaleString("en-GB") + " calls · " +
                   waiting.toLocaleString("en-GB") + " waiting";
        shown = { day: dayCalls, count: count, ready: ready, sent: sent, text: text };
        return [{ type: "FeatureCollection", features: passed }, text, minute];
      },
      /* The timeline's span and its marks (every 6 hours, in London time) for the day's run. */
      timeline: function (run) {
        if (!run) { return [noUpdate(), noUpdate(), noUpdate()]; }
        var marks = {};
        for (var t = run.start; t <= run.end; t += 6 * 3600) { marks[t] = london(t).slice(0, 5); }
        return [run.start, run.end, marks];
      }
    }
  });

  /* Markers: functions dash-leaflet finds by name ({"variable": "bluelight.callMarker"}). */
  window.bluelight = {
    callMarker: function (feature, latlng) {
      var p = feature.properties;
      if (p.waiting) {  /* on the stack: no vehicle sent yet (its own style, so the pressure shows) */
        return L.circleMarker(latlng, {
          radius: 8, color: "#d32f2f", weight: 3, fillColor: p.colour, fillOpacity: 0.35, dashArray: null,
          className: "call waiting " + (p.ready ? "ready" : "pending")
        });
      }
      return L.circleMarker(latlng, {
        radius: 6, color: p.ready ? "#222" : p.colour, weight: p.ready ? 1 : 2, fillColor: p.colour,
        fillOpacity: p.ready ? 0.9 : 0.2, dashArray: p.ready ? null : "2 2", className: p.ready ? "call ready" : "call pending"
      });
    },
    vehicleMarker: function (feature, latlng) {
      var p = feature.properties;
      var big = p.status === "winner" || p.status === "bidder" || p.status === "chosen";
      if (p.label) {  /* training: each vehicle named on the map */
        return L.circleMarker(latlng, {
          radius: 7, color: p.colour, weight: 3, fillColor: p.colour, fillOpacity: 0.5, className: "vehicle " + p.status
        }).bindTooltip(p.label, { permanent: true, direction: "right", className: "vehicle-label", offset: [6, 0] });
      }
      return L.circleMarker(latlng, {
        radius: big ? 7 : 4, color: p.colour, weight: big ? 3 : 1, fillColor: p.colour, fillOpacity: big ? 0.5 : 0.7,
        className: "vehicle " + p.status
      });
    },
    stationMarker: function (feature, latlng) {
      return L.circleMarker(latlng, { radius: 3, color: "#08306b", weight: 1, fillColor: "#08306b", fillOpacity: 0.8,
                                      interactive: true });
    },
    hospitalMarker: function (feature, latlng) {
      return L.circleMarker(latlng, { radius: 5, color: "#c2185b", weight: 2, fillColor: "#fff", fillOpacity: 1 });
    },
    /* The offline basemap's roads (under the tiles: seen only where tiles are off or did not load). */
    roadStyle: function (feature) {
      if (feature.properties.layer === "river") {
        return { color: "#7fa7c9", weight: 1, fillColor: "#cfe2f3", fillOpacity: 1 };
      }
      var c = feature.properties.road_class;
      if (c === "motorway") { return { color: "#a48fc4", weight: 3, opacity: 0.9 }; }
      if (c === "a_road") { return { color: "#c9a25b", weight: 2, opacity: 0.8 }; }
      return { color: "#b0b0b0", weight: 1, opacity: 0.8 };
    }
  };

  /* Clocks that count up (the live page's waiting calls and feed heartbeat): each shows its server-read age plus
     the time since the browser first saw that reading (data-stamp changes when the server redraws it). The text is
     the data-shown attribute, drawn by CSS: React owns the element's children, which a script must not touch. */
  function tickAgeClocks() {
    var now = Date.now();
    document.querySelectorAll(".age-clock").forEach(function (el) {
      if (el.dataset.seenStamp !== el.dataset.stamp) {
        el.dataset.seenStamp = el.dataset.stamp;
        el.dataset.seenAt = String(now);
      }
      var s = Math.max(0, Math.floor(parseFloat(el.dataset.age) + (now - parseFloat(el.dataset.seenAt)) / 1000));
      var m = Math.floor(s / 60), text = m + ":" + String(s % 60).padStart(2, "0");
      if (el.dataset.shown !== text) { el.dataset.shown = text; }
    });
  }
  window.setInterval(tickAgeClocks, 1000);
})();
