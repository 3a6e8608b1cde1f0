/*
 * The drawn table of the clean-up game and the animation of one step (an ES module; the
 * demonstration player and the game both use it, the experimenters' replay too).
 *
 *   const table = createTable(element, {kinds: ["duck", "lego"]});
 *     table.setup(initialCounts)      lays out the table for a game that starts with these counts
 *     table.draw(state)               state = {counts: {duck: 2, ...}, trays: {human: [kind...], robot: [kind...]}}
 *     table.animate(state, step, ms)  plays one step from `state`; step = {human, robot, collision, reward}
 *                                     (actions are kind names or "none"); resolves true when it ran
 *                                     to its end, false when cancelled; the caller then draws
 *     table.cancel()                  stops a running animation
 *   apply(state, step)                the state after a step (counts and trays)
 *
 * The figures are the page's inline <symbol>s when it has them (participant pages), so that
 * nothing is fetched while a step plays; drawn objects are reused from step to step.
 */
import { points, plural, countText } from "./words.js";

const global = window;
var SVG_NS = "http://www.w3.org/2000/svg";
  var SPRITE = "/static/img/figures.svg";
  var W = 600, H = 430;
  var TABLE = { x: 10, y: 104, w: 580, h: 212 };
  var AGENTS = {
    robot: { fig: { x: 18, y: 6, s: 86 }, label: { x: 112, y: 60 }, home: { x: 62, y: 98 },
      tray: { x: 322, y: 8, w: 268, h: 88 }, figId: "robot", handId: "gripper", arm: "#5d6b79" },
    human: { fig: { x: 18, y: 334, s: 86 }, label: { x: 112, y: 388 }, home: { x: 62, y: 332 },
      tray: { x: 322, y: 334, w: 268, h: 88 }, figId: "human", handId: "hand", arm: "#c98f68" }
  };
  var TRAY_ITEM = 30, TRAY_STEP = 32, TRAY_COLS = 8;

  function el(name, attrs, parent) {
    var e = document.createElementNS(SVG_NS, name);
    if (attrs) for (var k in attrs) if (attrs[k] !== undefined && attrs[k] !== null) e.setAttribute(k, attrs[k]);
    if (parent) parent.appendChild(e);
    return e;
  }
  function html(name, attrs, parent, text) {
    var e = document.createElement(name);
    if (attrs) for (var k in attrs) if (attrs[k] !== undefined && attrs[k] !== null) e.setAttribute(k, attrs[k]);
    if (text !== undefined) e.textContent = text;
    if (parent) parent.appendChild(e);
    return e;
  }
  function figureId(kind, kinds) {
    if (kind === "duck" || kind === "lego") return kind;
    return "kind" + (2 + (Math.max(0, kinds.indexOf(kind)) % 2));
  }
  /** The figures' symbols are inline in the participant pages (nothing to fetch during an
      animation); elsewhere the sprite file is referenced, fetched once. */
  function href(id) {
    return document.getElementById(id) && document.getElementById(id).tagName.toLowerCase() === "symbol" ? "#" + id : SPRITE + "#" + id;
  }
  function use(id, x, y, s, parent, cls) {
    return el("use", { href: href(id), x: x, y: y, width: s, height: s, "class": cls }, parent);
  }
  function ease(t) { return t < 0.5 ? 2 * t * t : 1 - Math.pow(-2 * t + 2, 2) / 2; }
  function lerp(a, b, t) { return a + (b - a) * t; }
  function clamp01(t) { return t < 0 ? 0 : t > 1 ? 1 : t; }
  function phase(t, a, b) { return clamp01((t - a) / (b - a)); }

  function copyState(s) {
    var counts = {};
    for (var k in s.counts) counts[k] = s.counts[k];
    return { counts: counts, trays: { human: s.trays.human.slice(), robot: s.trays.robot.slice() } };
  }

  /** The state after a step: chosen objects leave the table for the trays unless they collided. */
  function apply(state, step) {
    var next = copyState(state);
    if (!step.collision) {
      ["human", "robot"].forEach(function (who) {
        var a = step[who];
        if (a && a !== "none" && next.counts[a] > 0) {
          next.counts[a] -= 1;
          next.trays[who].push(a);
        }
      });
    }
    return next;
  }

  // ------------------------------------------------------------------ the table

  function createTable(host, opts) {
    opts = opts || {};
    var kinds = opts.kinds || [];
    var labels = { human: opts.humanLabel || "You", robot: opts.robotLabel || "Robot" };
    var svg = el("svg", { viewBox: "0 0 " + W + " " + H, "class": "table-svg", role: "img", focusable: "false" });
    var title = el("title", null, svg);
    var gBase = el("g", null, svg), gObjects = el("g", null, svg), gFx = el("g", { "class": "fx" }, svg);
    host.appendChild(svg);
    // Letters are sized in the drawing's units; a narrow drawing gets larger ones (CSS).
    function fit() { svg.classList.toggle("narrow", svg.getBoundingClientRect().width < 480); }
    if (global.ResizeObserver) new ResizeObserver(fit).observe(svg);
    fit();
    var slots = {};
    var anim = null;

    // The fixed scene: table, the two agents and their trays.
    el("rect", { x: TABLE.x, y: TABLE.y, width: TABLE.w, height: TABLE.h, rx: 16, "class": "svg-table" }, gBase);
    ["robot", "human"].forEach(function (who) {
      var a = AGENTS[who];
      use(a.figId, a.fig.x, a.fig.y, a.fig.s, gBase);
      var t = el("text", { x: a.label.x, y: a.label.y, "class": "svg-label" }, gBase);
      t.textContent = labels[who];
      el("rect", { x: a.tray.x, y: a.tray.y, width: a.tray.w, height: a.tray.h, rx: 12, "class": "svg-tray" }, gBase);
      var tl = el("text", { x: a.tray.x + 12, y: a.tray.y + 20, "class": "svg-tray-label" }, gBase);
      tl.textContent = who === "robot" ? labels.robot + "\u2019s tray" : (labels.human === "You" ? "Your tray" : labels.human + "\u2019s tray");
    });

    function regionOf(k) {
      var n = Math.max(1, kinds.length), w = TABLE.w / n;
      return { x: TABLE.x + k * w, w: w };
    }

    /** Slot positions for each kind, from the game's starting counts (they do not move). */
    function setup(initial) {
      slots = {};
      kinds.forEach(function (kind, k) {
        var n = Math.max(1, initial[kind] || 0), reg = regionOf(k);
        var size = 66, gap = 10, cols, rows;
        for (;;) {
          cols = Math.max(1, Math.min(n, Math.floor((reg.w - 16 + gap) / (size + gap))));
          rows = Math.ceil(n / cols);
          if (rows * (size + gap) - gap <= TABLE.h - 48 || size <= 30) break;
          size -= 6;
        }
        var bw = cols * (size + gap) - gap, bh = rows * (size + gap) - gap;
        var x0 = reg.x + (reg.w - bw) / 2, y0 = TABLE.y + 14 + (TABLE.h - 48 - bh) / 2;
        var list = [];
        for (var i = 0; i < n; i++) {
          list.push({ x: x0 + (i % cols) * (size + gap), y: y0 + Math.floor(i / cols) * (size + gap), s: size });
        }
        slots[kind] = list;
      });
    }

    function slot(kind, i) {
      var list = slots[kind] || [];
      if (i < list.length) return list[i];
      var last = list[list.length - 1] || { x: TABLE.x + 20, y: TABLE.y + 20, s: 60 };
      return { x: last.x, y: last.y, s: last.s };
    }
    function traySlot(who, i) {
      var t = AGENTS[who].tray;
      var perRow = TRAY_COLS, row = Math.floor(i / perRow), col = i % perRow;
      return { x: t.x + 12 + col * TRAY_STEP, y: t.y + 26 + (row % 2) * TRAY_STEP, s: TRAY_ITEM };
    }

    function describeState(state) {
      var onTable = kinds.map(function (k) { return countText(k, state.counts[k] || 0); }).join(", ");
      function tray(who) {
        if (!state.trays[who].length) return "empty";
        return kinds.filter(function (k) { return state.trays[who].indexOf(k) >= 0; }).map(function (k) {
          return countText(k, state.trays[who].filter(function (x) { return x === k; }).length);
        }).join(", ");
      }
      return "On the table: " + onTable + ". " + (labels.human === "You" ? "Your" : labels.human + "\u2019s") + " tray: " + tray("human") + ". Robot\u2019s tray: " + tray("robot") + ".";
    }

    // Drawn objects are kept and moved, not recreated: one pool of <use> per kind on the
    // table, one per tray, and one count label per kind.
    var pool = { table: {}, human: [], robot: [] }, countLabels = {};
    function pooled(list, i, kind) {
      var u = list[i];
      if (!u) { u = use(figureId(kind, kinds), 0, 0, 10, gObjects); list[i] = u; }
      var h = href(figureId(kind, kinds));
      if (u.getAttribute("href") !== h) u.setAttribute("href", h);
      u.removeAttribute("visibility");
      return u;
    }
    function place(u, p, cls) {
      u.setAttribute("x", p.x); u.setAttribute("y", p.y); u.setAttribute("width", p.s); u.setAttribute("height", p.s);
      u.setAttribute("class", cls);
    }
    function hideFrom(list, n) { for (var i = n; i < list.length; i++) list[i].setAttribute("visibility", "hidden"); }

    /** Draws a state; `hide` = {kind: index} leaves one object out (it is being animated). */
    function draw(state, hide) {
      kinds.forEach(function (kind, k) {
        var n = state.counts[kind] || 0, list = pool.table[kind] || (pool.table[kind] = []), used = 0;
        for (var i = 0; i < n; i++) {
          var p = slot(kind, i), u = pooled(list, used++, kind);
          place(u, p, "obj obj-" + kind);
          if (hide && hide[kind] === i) u.setAttribute("visibility", "hidden");
        }
        hideFrom(list, used);
        var reg = regionOf(k);
        var lab = countLabels[kind];
        if (!lab) lab = countLabels[kind] = el("text", { x: reg.x + reg.w / 2, y: TABLE.y + TABLE.h - 14, "text-anchor": "middle", "class": "svg-count" }, gObjects);
        lab.setAttribute("x", reg.x + reg.w / 2);
        lab.textContent = n === 0 ? "no " + plural(kind, 2) : countText(kind, n);
      });
      ["human", "robot"].forEach(function (who) {
        state.trays[who].forEach(function (kind, i) {
          place(pooled(pool[who], i, kind), traySlot(who, i), "tray-obj");
        });
        hideFrom(pool[who], state.trays[who].length);
      });
      title.textContent = describeState(state);
      svg.setAttribute("aria-label", describeState(state));
    }

    function clearFx() { while (gFx.firstChild) gFx.removeChild(gFx.firstChild); }

    function cancel() {
      if (anim) {
        anim.cancelled = true;
        if (anim.raf) cancelAnimationFrame(anim.raf);
        var done = anim.resolve;
        anim = null;
        clearFx();
        done(false);
      }
    }

    function bubble(who, text) {
      var a = AGENTS[who];
      var g = el("g", { "class": "svg-wait" }, gFx);
      var bx = 196, by = who === "robot" ? 30 : 356;
      el("rect", { x: bx, y: by, width: 110, height: 40, rx: 20, "class": "svg-bubble" }, g);
      use("wait", bx + 8, by + 6, 28, g);
      var t = el("text", { x: bx + 40, y: by + 26, "class": "svg-bubble-text" }, g);
      t.textContent = text;
      return g;
    }

    /** Animates one step from `state`: both reach at once, then pick or bump. */
    function animate(state, step, ms) {
      cancel();
      ms = Math.max(60, ms || 1200);
      return new Promise(function (resolve) {
        var me = { cancelled: false, resolve: resolve, raf: 0 };
        anim = me;
        clearFx();
        var hide = {};
        var movers = {};
        ["human", "robot"].forEach(function (who) {
          var kind = step[who];
          if (!kind || kind === "none") return;
          var idx = Math.max(0, (state.counts[kind] || 1) - 1);
          var from = slot(kind, idx);
          hide[kind] = idx;
          movers[who] = { kind: kind, from: from, to: traySlot(who, state.trays[who].length) };
        });
        draw(state, hide);
        // The picked objects (one, shared, in a collision) drawn on top so they can move.
        var objs = {};
        ["human", "robot"].forEach(function (who) {
          var m = movers[who];
          if (!m) return;
          if (step.collision && who === "robot" && objs.human) { objs.robot = objs.human; return; }
          objs[who] = use(figureId(m.kind, kinds), m.from.x, m.from.y, m.from.s, gFx, "obj moving");
        });
        var arms = {}, hands = {};
        ["robot", "human"].forEach(function (who) {
          var a = AGENTS[who];
          if (!movers[who]) { bubble(who, "waits"); return; }
          arms[who] = el("line", { x1: a.home.x, y1: a.home.y, x2: a.home.x, y2: a.home.y, "class": "svg-arm " + who + "-arm" }, gFx);
          hands[who] = use(a.handId, a.home.x - 20, a.home.y - 20, 40, gFx, "svg-hand");
        });
        var bump = null, reward = null;
        var start = performance.now();

        function handAt(who, x, y) {
          arms[who].setAttribute("x2", x);
          arms[who].setAttribute("y2", y);
          hands[who].setAttribute("x", x - 20);
          hands[who].setAttribute("y", y - 20);
        }
        function frame(now) {
          if (me.cancelled) return;
          var t = clamp01((now - start) / ms);
          ["human", "robot"].forEach(function (who) {
            var m = movers[who], a = AGENTS[who];
            if (!m) return;
            var cx = m.from.x + m.from.s / 2, cy = m.from.y + m.from.s / 2;
            // In a collision each hand stops short of the object, on its own side.
            if (step.collision) cy += (who === "robot" ? -m.from.s * 0.32 : m.from.s * 0.32);
            var reach = ease(phase(t, 0, 0.42));
            if (t <= 0.42) {
              handAt(who, lerp(a.home.x, cx, reach), lerp(a.home.y, cy, reach));
            } else if (step.collision) {
              var back = ease(phase(t, 0.62, 0.95));
              handAt(who, lerp(cx, a.home.x, back), lerp(cy, a.home.y, back));
            } else {
              var carry = ease(phase(t, 0.45, 0.92));
              var tx = m.to.x + m.to.s / 2, ty = m.to.y + m.to.s / 2;
              var hx = lerp(cx, tx, carry), hy = lerp(cy, ty, carry);
              handAt(who, hx, hy);
              var s = lerp(m.from.s, m.to.s, carry);
              objs[who].setAttribute("x", hx - s / 2);
              objs[who].setAttribute("y", hy - s / 2);
              objs[who].setAttribute("width", s);
              objs[who].setAttribute("height", s);
              if (t > 0.92) {
                var fade = 1 - phase(t, 0.92, 1);
                hands[who].setAttribute("opacity", fade);
                arms[who].setAttribute("opacity", fade);
              }
            }
          });
          if (step.collision && t > 0.42) {
            var m = movers.human || movers.robot;
            if (!bump) {
              bump = use("bump", 0, 0, 10, null, "svg-bump");
              gFx.insertBefore(bump, gFx.firstChild);
              var lab = el("text", { x: m.from.x + m.from.s / 2, y: m.from.y - 8, "text-anchor": "middle", "class": "svg-bump-text" }, gFx);
              lab.textContent = "Bump!";
            }
            var pop = phase(t, 0.42, 0.55), size = m.from.s * (0.8 + 0.9 * (pop < 1 ? pop : 1 - 0.08 * Math.sin((t - 0.55) * 30)));
            bump.setAttribute("x", m.from.x + m.from.s / 2 - size / 2);
            bump.setAttribute("y", m.from.y + m.from.s / 2 - size / 2);
            bump.setAttribute("width", size);
            bump.setAttribute("height", size);
            var shake = t < 0.8 ? Math.sin((t - 0.42) * 60) * 8 * (1 - phase(t, 0.42, 0.8)) : 0;
            var o = objs.human || objs.robot;
            o.setAttribute("transform", "rotate(" + shake + " " + (m.from.x + m.from.s / 2) + " " + (m.from.y + m.from.s / 2) + ")");
          }
          if (t > 0.45) {
            if (!reward) {
              reward = el("text", { x: TABLE.x + TABLE.w / 2, y: TABLE.y + 40, "text-anchor": "middle", "class": "svg-reward " + (step.reward < 0 ? "neg" : "pos") }, gFx);
              reward.textContent = points(step.reward);
            }
            var rt = phase(t, 0.45, 1);
            reward.setAttribute("y", TABLE.y + 46 - 18 * rt);
            reward.setAttribute("opacity", rt < 0.75 ? 1 : 1 - (rt - 0.75) * 4);
          }
          if (t < 1) {
            me.raf = requestAnimationFrame(frame);
          } else {
            anim = null;
            clearFx();
            draw(apply(state, step));
            resolve(true);
          }
        }
        me.raf = requestAnimationFrame(frame);
      });
    }

    return { svg: svg, setup: setup, draw: draw, animate: animate, cancel: cancel, describeState: describeState };
  }


export { createTable, apply, figureId, copyState, html };
