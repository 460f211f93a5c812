// The page: talks to the JSON API under /api/, draws the panels, edits the goal graph with the mouse.
"use strict";

(function () {
  const $ = (id) => document.getElementById(id);
  const state = { scene: null, view: null, layout: null, selected: null, polling: {} };

  async function api(method, path, body) {
    const options = { method: method, headers: {} };
    if (method !== "GET") {
      options.headers["Content-Type"] = "application/json";
      if (body !== undefined) options.body = typeof body === "string" ? body : JSON.stringify(body);
    }
    const response = await fetch(path, options);
    let data = null;
    try { data = await response.json(); } catch (e) { data = { error: response.statusText }; }
    return { ok: response.ok, status: response.status, data: data };
  }

  function status(message, isError) {
    const s = $("status");
    s.textContent = message || "";
    s.className = isError ? "error" : "";
  }

  function item(list, content, attrs) {
    const li = document.createElement("li");
    li.textContent = content;
    for (const [k, v] of Object.entries(attrs || {})) li.setAttribute(k, v);
    list.appendChild(li);
    return li;
  }

  function button(label, id, onClick, parent) {
    const b = document.createElement("button");
    b.type = "button";
    b.textContent = label;
    if (id) b.id = id;
    b.addEventListener("click", (ev) => { ev.stopPropagation(); onClick(); });
    parent.appendChild(b);
    return b;
  }

  function nodeName(id) {
    const n = state.view && state.view.nodes.find((x) => x.id === id);
    return n ? `${n.cls} (${n.id})` : id === 0 ? "table" : `node ${id}`;
  }

  // ------------------------------------------------------------------ the goal graph
  function showGraph(view, log) {
    state.view = view;
    state.layout = Diagram.draw($("graph"), view, state.scene, { onEdge: openEdge, onNode: clickNode, onBackground: closePopup }, state.selected);
    const removed = $("removed");
    removed.replaceChildren();
    if (view.removed.length) {
      const head = document.createElement("span");
      head.textContent = "Off the table (not in the goal): ";
      removed.appendChild(head);
      view.removed.forEach((n) => {
        const b = button(`${n.cls} (${n.id}): put back`, null, () => edit({ op: "restore_node", node: n.id }), removed);
        b.className = "restore";
        b.setAttribute("data-node", n.id);
      });
    }
    const v = $("validation");
    v.className = view.validation.ok ? "ok" : "error";
    v.textContent = view.validation.ok ? `valid goal graph (version ${view.version})` : view.validation.issues.map((i) => i.message).join("; ");
    const list = $("edit-log");
    list.replaceChildren();
    (log || view.log || []).forEach((line) => item(list, line));
    $("undo").disabled = !view.undo;
    $("redo").disabled = !view.redo;
    markStale();
  }

  async function edit(body, at) {
    const r = await api("POST", "/api/graph/edit", body);
    if (r.ok) {
      closePopup();
      state.selected = null;
      showGraph(r.data);
      status(r.data.log.join("; "));
      return true;
    }
    const where = at || (r.data.edge && state.layout.anchors[r.data.edge]);
    Diagram.refusal($("graph"), where, r.data.error);
    const e = $("edge-error");
    if (e) e.textContent = r.data.error;
    status(r.data.error, true);
    return false;
  }

  function relationSelect(options, chosen) {
    const s = document.createElement("select");
    s.id = "edge-relation";
    options.forEach((r) => {
      const o = document.createElement("option");
      o.value = r;
      o.textContent = r;
      if (r === chosen) o.selected = true;
      s.appendChild(o);
    });
    return s;
  }

  function popup(anchor, title) {
    const box = $("editor");
    box.replaceChildren();
    const h = document.createElement("div");
    h.className = "popup-title";
    h.textContent = title;
    box.appendChild(h);
    const scale = $("graph").getBoundingClientRect().width / 640;
    box.style.left = Math.max(0, Math.min(anchor.x * scale - 120, $("graph").clientWidth - 250)) + "px";
    box.style.top = (anchor.y * scale + 18) + "px";
    box.hidden = false;
    return box;
  }

  function closePopup() {
    $("editor").hidden = true;
    Diagram.refusal($("graph"), null, "");
  }

  function errorLine(box) {
    const e = document.createElement("div");
    e.id = "edge-error";
    e.className = "error";
    box.appendChild(e);
  }

  function openEdge(edge) {
    state.selected = null;
    const anchor = state.layout.anchors[edge.key];
    const box = popup(anchor, `${nodeName(edge.subject)} ${edge.relation} ${nodeName(edge.object)}`);
    const options = edge.support ? state.scene.support_relations : state.scene.relations.filter((r) => r !== "none");
    const select = relationSelect(options, edge.relation);
    box.appendChild(select);
    const old = { subject: edge.subject, relation: edge.relation, object: edge.object };
    button("Change", "edge-change", () => edit({ op: "change", edge: old, relation: select.value }, anchor), box);
    button("Delete", "edge-delete", () => edit({ op: "remove", edge: old }, anchor), box);
    button("Cancel", "edge-cancel", closePopup, box);
    errorLine(box);
  }

  function clickNode(id) {
    if (state.selected !== null && state.selected !== id) {
      const subject = state.selected;
      state.selected = null;
      showGraph(state.view);
      return openNewEdge(subject, id);
    }
    state.selected = id;
    showGraph(state.view);
    const c = state.layout.centres[id];
    const box = popup(c, nodeName(id));
    const hint = document.createElement("div");
    hint.className = "muted";
    hint.textContent = "click another object to relate them, or";
    box.appendChild(hint);
    button("Take off the table", "node-remove", () => edit({ op: "remove_node", node: id }, c), box);
    button("Cancel", "node-cancel", () => { state.selected = null; showGraph(state.view); closePopup(); }, box);
    errorLine(box);
  }

  function openNewEdge(subject, object) {
    const a = state.layout.centres[subject], b = state.layout.centres[object];
    const mid = { x: (a.x + b.x) / 2, y: (a.y + b.y) / 2 };
    const box = popup(mid, `new edge: ${nodeName(subject)} ... ${nodeName(object)}`);
    const select = relationSelect(state.scene.relations.filter((r) => r !== "none"), "left");
    box.appendChild(select);
    button("Add", "edge-add", () => edit({ op: "add", edge: { subject: subject, relation: select.value, object: object } }, mid), box);
    button("Swap", "edge-swap", () => openNewEdge(object, subject), box);
    button("Cancel", "edge-cancel", closePopup, box);
    errorLine(box);
  }

  async function simple(path) {
    const r = await api("POST", path);
    if (r.ok) { showGraph(r.data); status(r.data.log.join("; ")); } else status(r.data.error, true);
  }

  // ------------------------------------------------------------------ files
  async function refreshFiles() {
    const r = await api("GET", "/api/files");
    if (!r.ok) return;
    const s = $("load-name");
    s.replaceChildren();
    r.data.files.forEach((f) => { const o = document.createElement("option"); o.value = f.name; o.textContent = f.name; s.appendChild(o); });
  }

  async function save() {
    const r = await api("POST", "/api/graph/save", { name: $("save-name").value });
    if (r.ok) { status(`saved ${r.data.saved.join(" and ")} in ${r.data.workdir}`); refreshFiles(); } else status(r.data.error, true);
  }

  async function load() {
    const name = $("load-name").value;
    if (!name) return status("no saved graph in the working folder yet", true);
    const r = await api("POST", "/api/graph/load", { name: name });
    if (r.ok) { showGraph(r.data); status(r.data.log.join("; ")); } else status(r.data.error, true);
  }

  async function upload(file) {
    const text = await file.text();
    let doc;
    try { doc = JSON.parse(text); } catch (e) { return status(`${file.name}: not valid JSON`, true); }
    const r = await api("PUT", "/api/graph", doc);
    if (r.ok) { showGraph(r.data); status(`opened ${file.name}`); } else status(r.data.error, true);
  }

  // ------------------------------------------------------------------ imagine and rearrange
  function checksList(list, checks) {
    list.replaceChildren();
    checks.forEach((c) => item(list, (c.holds ? "\u2713 " : "\u2717 ") + c.text, { "data-key": c.key, class: c.holds ? "holds" : "broken" }));
  }

  function markStale() {
    const v = state.view && state.view.version;
    document.querySelectorAll("[data-version]").forEach((n) => n.classList.toggle("stale", Number(n.getAttribute("data-version")) !== v));
  }

  function showImagined(data) {
    const job = data.job, result = data.result, s = $("imagine-status");
    s.textContent = job.state === "running" ? `imagining... ${job.message}` : job.state === "failed" ? `failed: ${job.error}` :
      "Press Imagine to see the goal scene of this graph.";
    s.className = job.state === "failed" ? "error" : "muted";
    if (!result || job.state === "running") return;
    Diagram.topdown($("topdown"), result.topdown, state.scene.class_colours);
    $("topdown").setAttribute("data-version", result.version);
    const held = result.checks.filter((c) => c.holds).length;
    s.textContent = `imagined in ${result.seconds} s for graph version ${result.version}: ${held} of ${result.checks.length} edges hold` +
      (result.unresolved.length ? `; unresolved: ${result.unresolved.join("; ")}` : "");
    s.setAttribute("data-version", result.version);
    s.setAttribute("data-state", job.state);
    checksList($("checks"), result.checks);
    markStale();
  }

  function figure(parent, src, caption, id) {
    const f = document.createElement("figure");
    const img = document.createElement("img");
    img.src = src;
    img.alt = caption;
    if (id) img.id = id;
    const c = document.createElement("figcaption");
    c.textContent = caption;
    f.append(img, c);
    parent.appendChild(f);
  }

  function cells(row, values) {
    values.forEach(([text, cls]) => {
      const td = document.createElement("td");
      td.textContent = text;
      if (cls) td.className = cls;
      row.appendChild(td);
    });
  }

  // a table seen from files: the move plan (moves, what could not be planned, the picture, plan.json)
  function showPlan(result) {
    $("plan").hidden = false;
    $("pictures").replaceChildren();
    $("steps").replaceChildren();
    const picture = $("plan-picture");
    picture.replaceChildren();
    if (result.image) figure(picture, result.image, `the plan from above: each move numbered, its grasp -> its place`, "picture-plan");
    const body = $("plan-moves").querySelector("tbody");
    body.replaceChildren();
    const xyz = (v) => v.map((x) => x.toFixed(1)).join(", ");
    result.plan.forEach((m) => {
      const tr = document.createElement("tr");
      tr.setAttribute("data-node", m.node);
      cells(tr, [[String(m.order), "number"], [`${m.cls} (${m.node})`], [m.grasp_kind + (m.kind !== "move" ? ` (${m.kind})` : "")],
        [`${m.width_cm.toFixed(1)} cm`, "number"], [xyz(m.from_cm), "number"], [xyz(m.to_cm), "number"], [m.sentence]]);
      body.appendChild(tr);
    });
    const unplanned = $("unplanned");
    unplanned.replaceChildren();
    result.unplanned.forEach((u) => item(unplanned, `not planned: ${u.cls} (${u.node}): ${u.reason}`, { "data-node": u.node }));
    const link = $("plan-download");
    link.hidden = !result.download;
    if (result.download) link.href = result.download;
  }

  function showRearranged(data) {
    const job = data.job, result = data.result, s = $("rearrange-status");
    const planning = data.mode === "plan";
    const progress = $("progress");
    progress.replaceChildren();
    if (job.state === "running" || job.state === "failed") job.messages.forEach((m) => item(progress, m));
    s.className = job.state === "failed" ? "error" : "muted";
    s.setAttribute("data-state", job.state);
    if (job.state === "running") { s.textContent = `${planning ? "planning" : "rearranging"}... ${job.message}`; return; }
    if (job.state === "failed") { s.textContent = `failed: ${job.error}`; return; }
    if (!result) {
      s.textContent = planning ? "Press Plan moves to plan what a real arm would do: a grasp and a place for every move, in the table frame." :
        "Press Rearrange to run it in the simulator.";
      return;
    }
    const counts = planning ? `${result.moves} moves planned, ${result.unplanned.length} objects not planned` : `${result.moves} moves`;
    s.textContent = `${result.complete ? "complete" : "not complete"}: ${result.reason} (${counts}, ${result.seconds} s, graph version ${result.version})`;
    s.setAttribute("data-version", result.version);
    if (planning) {
      showPlan(result);
      const log = $("action-log");
      log.replaceChildren();
      result.log.forEach((line) => item(log, line));
      checksList($("final-checks"), result.checks);
      markStale();
      return;
    }
    $("plan").hidden = true;
    const pictures = $("pictures");
    pictures.replaceChildren();
    figure(pictures, result.images.before, "before (from above)", "picture-before");
    figure(pictures, result.images.after, "after (from above)", "picture-after");
    figure(pictures, result.images.view, "after (the camera's view)", "picture-view");
    const steps = $("steps");
    steps.replaceChildren();
    result.steps.filter((st) => st.image).forEach((st) => figure(steps, st.image, `${st.index + 1}. ${st.sentence}`));
    const log = $("action-log");
    log.replaceChildren();
    result.log.forEach((line) => item(log, line));
    checksList($("final-checks"), result.checks);
    markStale();
  }

  async function poll(name, show) {
    const r = await api("GET", `/api/${name}`);
    if (!r.ok) return status(r.data.error, true);
    show(r.data);
    const running = r.data.job.state === "running";
    $(name).disabled = running;
    if (running) state.polling[name] = setTimeout(() => poll(name, show), 400);
    else if (r.data.job.state === "done") {
      status(`${name}: ${r.data.job.message}`);
      // planning imagines the goal first when the graph changed: show the goal it planned for
      if (name === "rearrange" && r.data.mode === "plan" && state.polling.rearrange) poll("imagine", showImagined);
    }
  }

  async function start(name, show) {
    const r = await api("POST", `/api/${name}`);
    if (!r.ok) {
      status(r.data.error, true);
      const s = $(`${name}-status`);
      s.textContent = r.data.error;
      s.className = "error";
      return;
    }
    status(`${name}: started`);
    poll(name, show);
  }

  // ------------------------------------------------------------------ start
  async function main() {
    const scene = await api("GET", "/api/scene");
    if (!scene.ok) return status(scene.data.error, true);
    state.scene = scene.data;
    $("scene-name").textContent = `${scene.data.name} (${scene.data.kind}, segmenter ${scene.data.segmenter})`;
    for (let v = 0; v < scene.data.views; v++) {
      const a = document.createElement("a");
      a.href = `/api/observation/${v}.png`;
      a.target = "_blank";
      const img = document.createElement("img");
      img.src = a.href;
      img.className = "observation";
      img.alt = `view ${v + 1}: each object's outline, id and class`;
      a.appendChild(img);
      $("views").appendChild(a);
    }
    const objects = $("objects");
    scene.data.objects.forEach((o) => item(objects, `${o.node}: ${o.cls}` + (o.confidence < 1 ? ` (${o.confidence})` : "")));
    if (scene.data.rearrange === "plan") {
      $("final-checks-title").textContent = "The goal graph's edges once every planned move is made";
      $("rearrange").textContent = "Plan moves";
      $("rearrange").title = "plan the moves a real arm would make (sgbot plan): plan.json and plan.png in the working folder";
      $("rearrange-title").textContent = "Move plan (for a real arm)";
    }
    const graph = await api("GET", "/api/graph");
    if (graph.ok) showGraph(graph.data);
    $("undo").addEventListener("click", () => simple("/api/graph/undo"));
    $("redo").addEventListener("click", () => simple("/api/graph/redo"));
    $("reset").addEventListener("click", () => simple("/api/graph/reset"));
    $("imagine").addEventListener("click", () => start("imagine", showImagined));
    $("rearrange").addEventListener("click", () => start("rearrange", showRearranged));
    $("save").addEventListener("click", save);
    $("load").addEventListener("click", load);
    $("upload").addEventListener("change", (ev) => { if (ev.target.files.length) upload(ev.target.files[0]); ev.target.value = ""; });
    document.addEventListener("keydown", (ev) => {
      if (ev.key === "Escape") { state.selected = null; closePopup(); showGraph(state.view); }
      if ((ev.ctrlKey || ev.metaKey) && ev.key === "z" && ev.target.tagName !== "INPUT") simple(ev.shiftKey ? "/api/graph/redo" : "/api/graph/undo");
    });
    refreshFiles();
    poll("imagine", showImagined);
    poll("rearrange", showRearranged);
    document.body.setAttribute("data-ready", "1");
  }

  main();
})();
