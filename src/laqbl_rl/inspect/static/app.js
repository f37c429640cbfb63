// The inspection page: polls /api/state, shows the hand camera (shift/zoom in the page), answers queries.
"use strict";

const S = { token: sessionStorage.getItem("laqbl-operator-token"), pendingId: null, shown: null,
            zoom: 1, x: 0, y: 0, drag: null, seenAt: {}, state: null };
const $ = (id) => document.getElementById(id);
const W = 480, H = 360, PAN = 24;

async function api(method, path, body) {
  const headers = { "Content-Type": "application/json" };
  if (S.token) headers["X-Operator-Token"] = S.token;
  const r = await fetch(path, { method, headers, body: body === undefined ? undefined : JSON.stringify(body) });
  let data = null;
  try { data = await r.json(); } catch (e) { data = null; }
  return { ok: r.ok, status: r.status, data };
}

async function connect() {
  const r = await api("POST", "/api/connect", S.token ? { token: S.token } : {});
  if (r.ok) {
    S.token = r.data.token;
    sessionStorage.setItem("laqbl-operator-token", S.token);
  } else {
    S.token = null;
    sessionStorage.removeItem("laqbl-operator-token");
    $("message").textContent = r.data && r.data.error ? r.data.error : `connect failed (${r.status})`;
  }
}

// -- the view: client-side shift and zoom of the camera image -------------------------------------------
function clampView() {
  S.zoom = Math.min(8, Math.max(1, S.zoom));
  const mx = (S.zoom - 1) * W / 2, my = (S.zoom - 1) * H / 2;
  S.x = Math.min(mx, Math.max(-mx, S.x));
  S.y = Math.min(my, Math.max(-my, S.y));
  $("view").style.transform = `translate(${S.x}px, ${S.y}px) scale(${S.zoom})`;
  $("zoom-level").textContent = `zoom ${S.zoom.toFixed(1)}\u00d7, shift (${Math.round(S.x)}, ${Math.round(S.y)}) px`;
}
function zoomBy(f) { S.zoom *= f; S.x *= f; S.y *= f; clampView(); }
function panBy(dx, dy) { S.x += dx; S.y += dy; clampView(); }
function resetView() { S.zoom = 1; S.x = 0; S.y = 0; clampView(); }

function setupView() {
  const vp = $("viewport");
  vp.addEventListener("mousedown", (e) => { S.drag = [e.clientX, e.clientY]; vp.style.cursor = "grabbing"; });
  window.addEventListener("mouseup", () => { S.drag = null; vp.style.cursor = "grab"; });
  window.addEventListener("mousemove", (e) => {
    if (!S.drag) return;
    panBy(e.clientX - S.drag[0], e.clientY - S.drag[1]);
    S.drag = [e.clientX, e.clientY];
  });
  vp.addEventListener("wheel", (e) => { e.preventDefault(); zoomBy(e.deltaY < 0 ? 1.2 : 1 / 1.2); }, { passive: false });
  $("zoom-in").onclick = () => zoomBy(1.25);
  $("zoom-out").onclick = () => zoomBy(0.8);
  $("pan-left").onclick = () => panBy(PAN, 0);
  $("pan-right").onclick = () => panBy(-PAN, 0);
  $("pan-up").onclick = () => panBy(0, PAN);
  $("pan-down").onclick = () => panBy(0, -PAN);
  $("view-reset").onclick = resetView;
  document.addEventListener("keydown", (e) => {
    const k = e.key;
    if (k === "+" || k === "=") zoomBy(1.25);
    else if (k === "-" || k === "_") zoomBy(0.8);
    else if (k === "0") resetView();
    else if (k === "ArrowLeft" || k === "a") panBy(PAN, 0);
    else if (k === "ArrowRight" || k === "d") panBy(-PAN, 0);
    else if (k === "ArrowUp" || k === "w") panBy(0, PAN);
    else if (k === "ArrowDown" || k === "s") panBy(0, -PAN);
    else if (k >= "1" && k <= "5" && S.state) {
      const o = S.state.options[Number(k) - 1];
      if (o) answer(o.id);
    } else return;
    e.preventDefault();
  });
  clampView();
}

// -- answers ----------------------------------------------------------------------------------------------
async function answer(option) {
  if (S.pendingId === null) { $("message").textContent = "no query is pending"; return; }
  const r = await api("POST", "/api/answer", { query_id: S.pendingId, option });
  $("message").textContent = r.ok ? "" : (r.data && r.data.error ? r.data.error : `answer failed (${r.status})`);
  if (r.ok) poll(false);
}

function fmt(x) { return Number(x).toFixed(2); }

function buildOptions(options) {
  const box = $("answers"), map = $("mapping").querySelector("tbody");
  box.innerHTML = ""; map.innerHTML = "";
  options.forEach((o, i) => {
    const b = document.createElement("button");
    b.className = "answer"; b.dataset.option = o.id; b.disabled = true;
    b.innerHTML = `${i + 1}. ${o.label}<span class="o">O = ${fmt(o.output.normal)} / ${fmt(o.output.abnormal)}</span>`;
    b.onclick = () => answer(o.id);
    box.appendChild(b);
    const tr = document.createElement("tr");
    tr.innerHTML = `<td>${i + 1}</td><td>${o.label}</td><td>${fmt(o.output.normal)}</td>` +
                   `<td>${fmt(o.output.abnormal)}</td><td>${fmt(o.output.null)}</td>`;
    map.appendChild(tr);
  });
}

// -- the state ----------------------------------------------------------------------------------------------
function render(st) {
  if (!S.state) buildOptions(st.options);
  S.state = st;
  const c = $("control");
  c.className = "control " + (st.you_control ? "you" : st.controlled ? "other" : "");
  c.textContent = st.you_control ? "you control this inspection" : st.controlled ? "another operator controls it" :
                  "nobody controls it";
  $("task").textContent = st.task || "\u2013";
  $("uncertain").textContent = st.uncertain || "\u2013";
  $("episode").textContent = st.episode;
  $("step").textContent = st.step;
  $("max-steps").textContent = st.max_steps;
  $("return").textContent = st.return === undefined ? "\u2013" : Number(st.return).toFixed(2);
  $("position").textContent = st.position ? `(${st.position[0]}, ${st.position[1]})` : "\u2013";
  $("done").textContent = st.done ? "yes" : "no";
  $("ended-by").textContent = st.ended_by ? st.ended_by + (st.gauge ? ` (the gauge read ${st.gauge})` : "") : "\u2013";
  if (changed("belief", st.belief)) fillBelief(st.belief || []);
  if (changed("answers", st.answers)) fillAnswers(st.answers || []);
  const p = st.pending, status = $("status"), vp = $("viewport");
  S.pendingId = p ? p.query_id : null;
  document.querySelectorAll("button.answer").forEach((b) => { b.disabled = !(p && st.you_control); });
  if (p) {
    if (!(p.query_id in S.seenAt)) S.seenAt[p.query_id] = Date.now();
    const left = p.timeout_s === null ? "" :
      ` (${Math.max(0, Math.round(p.timeout_s - (Date.now() - S.seenAt[p.query_id]) / 1000))} s left)`;
    status.className = "status query";
    setHTML(status, `<span id="query-id" data-query-id="${p.query_id}">Query ${p.query_id}</span> ` +
                    `at step ${p.step}: what does the gauge read?${left}`);
    vp.className = "viewport query";
    showImage(`/api/query/${p.query_id}.png`);
  } else {
    status.className = "status" + (st.done ? " done" : "");
    setHTML(status, st.status === "error" ? `error: ${st.error}` : st.done ?
      `episode ${st.episode} over: ${st.ended_by}` : `the robot is moving (episode ${st.episode}, step ${st.step})`);
    vp.className = "viewport";
    showImage(`/api/view.png?e=${st.episode}&s=${st.step}`);
  }
  const more = st.max_episodes === null || st.episode < st.max_episodes;
  $("next").hidden = !(st.done && st.status === "done" && st.you_control && more);
}

// rebuild a part of the page only when its data changed (elements stay put for the operator and for tests)
const last = {};
function changed(name, value) {
  const k = JSON.stringify(value);
  if (last[name] === k) return false;
  last[name] = k;
  return true;
}
function setHTML(el, html) { if (changed("html-" + el.id, html)) el.innerHTML = html; }

function fillBelief(belief) {
  const tb = $("belief").querySelector("tbody");
  tb.innerHTML = "";
  belief.forEach((b) => {
    const tr = document.createElement("tr");
    tr.dataset.formula = b.formula; tr.dataset.weight = String(b.weight);
    tr.innerHTML = `<td class="f"></td><td>${b.weight.toFixed(4)}</td>` +
                   `<td><span class="bar" style="width:${Math.round(120 * b.weight)}px"></span></td>`;
    tr.querySelector("td.f").textContent = b.formula;
    tb.appendChild(tr);
  });
}

function fillAnswers(answers) {
  const log = $("answer-log");
  log.innerHTML = "";
  answers.forEach((a) => {
    const li = document.createElement("li");
    li.dataset.queryId = a.query_id;
    li.textContent = `query ${a.query_id} (step ${a.step}): ${a.option} \u2192 O(normal) ${fmt(a.output.normal)}, ` +
                     `O(abnormal) ${fmt(a.output.abnormal)}`;
    log.appendChild(li);
  });
}

function showImage(src) {
  if (S.shown === src) return;
  S.shown = src;
  $("view").src = src;
}

async function poll(again = true) {
  try {
    const r = await api("GET", "/api/state");
    if (r.ok) render(r.data);
  } catch (e) {
    $("status").textContent = "the server is not answering";
  }
  if (again) setTimeout(poll, 250);
}

window.addEventListener("pagehide", () => {
  if (S.token) fetch("/api/disconnect", { method: "POST", keepalive: true, headers: { "X-Operator-Token": S.token } });
});

$("next").onclick = async () => {
  const r = await api("POST", "/api/next");
  $("message").textContent = r.ok ? "" : (r.data && r.data.error) || `next failed (${r.status})`;
};

setupView();
connect().then(() => poll());
