// The goal graph as an SVG diagram, seen from the viewer (left is left, behind is up), and the
// imagined scene from above. Plain DOM code, no library: window.Diagram.draw / refusal / topdown.
"use strict";

(function () {
  const SVG = "http://www.w3.org/2000/svg";
  const W = 640, TOP = 34, HEIGHT = 340, LEFT = 70, WIDTH = 500, TABLE_Y = 424;

  function el(name, attrs, parent) {
    const node = document.createElementNS(SVG, name);
    for (const [k, v] of Object.entries(attrs || {})) node.setAttribute(k, String(v));
    if (parent) parent.appendChild(node);
    return node;
  }

  function text(parent, x, y, content, attrs) {
    const t = el("text", Object.assign({ x: x, y: y }, attrs || {}), parent);
    t.textContent = content;
    return t;
  }

  function darkText(hex) {
    const h = (hex || "#888888").replace("#", "");
    const [r, g, b] = [0, 2, 4].map((i) => parseInt(h.slice(i, i + 2), 16) / 255);
    return 0.299 * r + 0.587 * g + 0.114 * b > 0.55;
  }

  // where a node sits in the drawing (its x, y in [0, 1], y up)
  function place(node) {
    return { x: LEFT + node.x * WIDTH, y: TOP + (1 - node.y) * HEIGHT };
  }

  // the point where the segment from the centre of a w x h box towards (dx, dy) leaves the box
  function clip(p, dx, dy, w, h) {
    const sx = dx === 0 ? Infinity : (w / 2 + 6) / Math.abs(dx);
    const sy = dy === 0 ? Infinity : (h / 2 + 6) / Math.abs(dy);
    const s = Math.min(sx, sy);
    return { x: p.x + dx * s, y: p.y + dy * s };
  }

  function markers(svg, colours) {
    const defs = el("defs", {}, svg);
    for (const [rel, colour] of Object.entries(colours)) {
      const m = el("marker", { id: "arrow-" + rel.replace(/ /g, "-"), viewBox: "0 0 10 10", refX: 9, refY: 5,
        markerWidth: 7, markerHeight: 7, orient: "auto-start-reverse" }, defs);
      el("path", { d: "M 0 0 L 10 5 L 0 10 z", fill: colour }, m);
    }
  }

  // a node: its class and id, and under them (inside the box) the support edges it has on the table
  function drawNode(layer, node, pos, scene, supports, selected) {
    const colour = scene.class_colours[node.cls] || "#888888";
    const label = node.cls + " " + node.id;
    const captions = supports.map((e) => e.relation + " table");
    const w = Math.max(70, 8.5 * label.length + 14, ...captions.map((c) => 6.4 * c.length + 14));
    const h = 28 + 14 * captions.length;
    const g = el("g", { class: "node" + (selected ? " selected" : ""), "data-node": node.id,
      transform: `translate(${pos.x},${pos.y})` }, layer);
    el("rect", { x: -w / 2, y: -h / 2, width: w, height: h, rx: 9, fill: colour }, g);
    const ink = darkText(colour) ? "on-light" : "on-dark";
    text(g, 0, -h / 2 + 19, label, { "text-anchor": "middle", class: ink });
    supports.forEach((edge, k) => {
      const cap = el("g", { class: "support-caption " + ink, "data-edge": edge.key }, g);
      text(cap, 0, -h / 2 + 33 + 14 * k, captions[k], { "text-anchor": "middle" });
    });
    return { w: w, h: h };
  }

  function drawEdge(layer, labels, edge, a, b, sizeA, sizeB, offset, colours) {
    const dx = b.x - a.x, dy = b.y - a.y;
    const len = Math.hypot(dx, dy) || 1;
    const nx = -dy / len, ny = dx / len;  // the perpendicular, for pairs with several edges
    const bend = { x: (a.x + b.x) / 2 + nx * offset * 2, y: (a.y + b.y) / 2 + ny * offset * 2 };
    const start = clip(a, bend.x - a.x, bend.y - a.y, sizeA.w, sizeA.h);
    const end = clip(b, bend.x - b.x, bend.y - b.y, sizeB.w, sizeB.h);
    const colour = colours[edge.relation] || "#555555";
    el("path", { class: "edge", "data-edge": edge.key, d: `M ${start.x} ${start.y} Q ${bend.x} ${bend.y} ${end.x} ${end.y}`,
      stroke: colour, fill: "none", "marker-end": `url(#arrow-${edge.relation.replace(/ /g, "-")})` }, layer);
    const mid = { x: 0.25 * start.x + 0.5 * bend.x + 0.25 * end.x, y: 0.25 * start.y + 0.5 * bend.y + 0.25 * end.y };
    const g = el("g", { class: "edge-label", "data-edge": edge.key, tabindex: 0 }, labels);
    const w = 10 + 7.2 * edge.relation.length;
    el("rect", { x: mid.x - w / 2, y: mid.y - 10, width: w, height: 20, rx: 5, stroke: colour }, g);
    text(g, mid.x, mid.y + 4, edge.relation, { "text-anchor": "middle", fill: colour });
    return mid;
  }

  // the goal graph of view (GET /api/graph) into svg; handlers.onNode(id), onEdge(edge), each with the
  // clicked element; returns {anchors: {edge key: {x, y}}, centres: {node: {x, y}}} for popups and refusals
  function draw(svg, view, scene, handlers, selected) {
    svg.replaceChildren();
    markers(svg, scene.relation_colours);
    const byId = {}, sizes = {}, centres = {}, anchors = {};
    view.nodes.forEach((n) => { byId[n.id] = n; centres[n.id] = place(n); });
    const table = el("g", { class: "table" }, svg);
    el("rect", { x: 20, y: TABLE_Y, width: W - 40, height: 26, rx: 4 }, table);
    text(table, W / 2, TABLE_Y + 18, "table (the support of every object)", { "text-anchor": "middle" });
    const edgeLayer = el("g", { class: "edges" }, svg), nodeLayer = el("g", { class: "nodes" }, svg);
    const labelLayer = el("g", { class: "labels" }, svg);
    const supports = {};
    view.edges.filter((e) => e.support).forEach((e) => (supports[e.subject] = (supports[e.subject] || []).concat([e])));
    view.nodes.forEach((n) => { sizes[n.id] = drawNode(nodeLayer, n, centres[n.id], scene, supports[n.id] || [], selected === n.id); });
    const pairs = {};
    view.edges.filter((e) => !e.support && byId[e.subject] && byId[e.object]).forEach((e) => {
      const pair = [Math.min(e.subject, e.object), Math.max(e.subject, e.object)].join("-");
      (pairs[pair] = pairs[pair] || []).push(e);
    });
    for (const edges of Object.values(pairs)) {
      edges.forEach((e, k) => {
        const sign = e.subject < e.object ? 1 : -1;  // the same side whichever way the edge points
        const offset = sign * (edges.length === 1 ? 0 : (k - (edges.length - 1) / 2) * 22);
        anchors[e.key] = drawEdge(edgeLayer, labelLayer, e, centres[e.subject], centres[e.object],
          sizes[e.subject], sizes[e.object], offset, scene.relation_colours);
      });
    }
    view.edges.filter((e) => e.support).forEach((e) => {
      const c = centres[e.subject];
      if (c) anchors[e.key] = { x: c.x, y: c.y + sizes[e.subject].h / 2 };
    });
    svg.querySelectorAll(".edge-label, .support-caption").forEach((g) => {
      const edge = view.edges.find((e) => e.key === g.getAttribute("data-edge"));
      g.addEventListener("click", (ev) => { ev.stopPropagation(); handlers.onEdge(edge, g); });
    });
    svg.querySelectorAll(".node").forEach((g) => {
      g.addEventListener("click", (ev) => { ev.stopPropagation(); handlers.onNode(Number(g.getAttribute("data-node")), g); });
    });
    svg.onclick = () => handlers.onBackground();
    return { anchors: anchors, centres: centres };
  }

  // a refused edit's message beside its edge (or between the two nodes of a new edge)
  function refusal(svg, at, message) {
    svg.querySelectorAll(".refusal").forEach((n) => n.remove());
    if (!at) return;
    const g = el("g", { class: "refusal" }, svg);
    const words = message.split(" "), lines = [""];
    words.forEach((w) => {
      if ((lines[lines.length - 1] + " " + w).length > 46 && lines.length < 5) lines.push(w);
      else lines[lines.length - 1] = (lines[lines.length - 1] + " " + w).trim();
    });
    const width = 7 * Math.max(...lines.map((l) => l.length)) + 16, height = 16 * lines.length + 10;
    const x = Math.min(Math.max(at.x - width / 2, 4), W - width - 4), y = Math.max(at.y + 16, 4);
    el("rect", { x: x, y: y, width: width, height: height, rx: 6 }, g);
    lines.forEach((l, k) => text(g, x + 8, y + 18 + 16 * k, l));
  }

  // the imagined scene from above (GET /api/imagine's result.topdown) into svg
  function topdown(svg, data, colours) {
    svg.replaceChildren();
    const [x0, x1, y0, y1] = data.table;
    const m = 24, s = Math.min((500 - 2 * m) / (x1 - x0 + 0.1), (420 - 2 * m) / (y1 - y0 + 0.1));
    const px = (x) => m + (x - x0 + 0.05) * s, py = (y) => m + (y1 - y + 0.05) * s;
    el("rect", { class: "tabletop", x: px(x0), y: py(y1), width: (x1 - x0) * s, height: (y1 - y0) * s }, svg);
    const observed = el("g", { class: "observed" }, svg);
    data.observed.forEach((o) => o.points.forEach(([x, y]) =>
      el("circle", { cx: px(x), cy: py(y), r: 1.3, fill: colours[o.cls] || "#888" }, observed)));
    const imagined = el("g", { class: "imagined-layer" }, svg);
    data.imagined.forEach((o) => {
      const colour = colours[o.cls] || "#888";
      o.points.forEach(([x, y]) => el("circle", { cx: px(x), cy: py(y), r: 1.1, fill: colour, class: "imagined-point" }, imagined));
      el("polygon", { class: "imagined", "data-node": o.node, "data-cls": o.cls, "data-cx": o.box[3], "data-cy": o.box[4],
        points: o.footprint.map(([x, y]) => px(x) + "," + py(y)).join(" "), fill: colour }, imagined);
      text(imagined, px(o.box[3]), py(o.box[4]) + 4, o.cls + " " + o.node, { "text-anchor": "middle", class: "box-label" });
    });
    text(svg, 250, 414, "dots: observed clouds (faint) and imagined points; outlines: imagined boxes", { "text-anchor": "middle", class: "caption" });
  }

  window.Diagram = { draw: draw, refusal: refusal, topdown: topdown };
})();
