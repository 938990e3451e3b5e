// clothcli review page: a grid of iterations, keyboard first. No framework, no build step.
// A tile's verdict changes only when the server answers that the catalog committed it.
"use strict";

const TOKEN = new URLSearchParams(location.search).get("token") || "";
// the page number lives in the URL (1-based), so a reload or a bookmark comes back to the same page
const START_PAGE = Math.max(0, (parseInt(new URLSearchParams(location.search).get("page"), 10) || 1) - 1);
const POLL_MS = 1500;
const $ = (id) => document.getElementById(id);

const state = {
  page: 0, pages: 1, total: 0, items: [], focus: 0, lastReview: 0, counts: null,
  notes: {},        // iteration id -> note kept for its next verdict
  undo: [],         // [{label, pairs: [[iteration id, review id], ...]}], newest last
  details: {},      // iteration id -> {key, data} of /api/iteration
  busy: 0,
};

function withToken(path) {
  return path + (path.includes("?") ? "&" : "?") + "token=" + encodeURIComponent(TOKEN);
}

async function api(path, body) {
  const options = body === undefined ? {headers: {"X-Clothcli-Token": TOKEN}} : {
    method: "POST", body: JSON.stringify(body),
    headers: {"X-Clothcli-Token": TOKEN, "Content-Type": "application/json"},
  };
  const response = await fetch(path, options);
  const text = await response.text();
  let data = null;
  try { data = JSON.parse(text); } catch (_e) { data = {error: text.trim()}; }
  if (!response.ok) throw new Error((data && data.error) || `HTTP ${response.status}`);
  return data;
}

function status(text, error = false) {
  const bar = $("status");
  bar.textContent = text;
  bar.classList.toggle("error", error);
}

function el(tag, cls, text) {
  const node = document.createElement(tag);
  if (cls) node.className = cls;
  if (text !== undefined) node.textContent = text;
  return node;
}

function shortRef(item) {
  // session ids are g0042-c-20261212T121900-1a2b: the garment is shown apart, the tail tells sessions apart
  const tail = item.session.split("-").pop();
  return `garment ${item.garment} · session …${tail} · #${item.index}`;
}

function stateOf(item) { return item.verdict || "unreviewed"; }

function stateBadge(item) {
  const badge = el("span", `badge state-${stateOf(item)}`);
  if (item.verdict) {
    badge.textContent = item.verdict + (item.source === "person" ? "" : ` (${item.source})`);
    if (item.source !== "person") badge.classList.add("auto-source");
    if (item.review) badge.title = `${item.review.verdict} by ${item.review.author} (${item.review.source}) at ${item.review.created_at}`;
  } else {
    badge.textContent = "unreviewed";
  }
  return badge;
}

function autoBadge(item) {
  const badge = el("span", "badge " + (item.contact ? "contact" : "nocontact"),
    `${item.contact ? "contact" : "no contact"} ${item.score.toFixed(3)}`);
  badge.title = `automatic verdict at collection: ${item.outcome}, contact measure ${item.score.toFixed(4)}`;
  return badge;
}

function buildTile(item, position) {
  const tile = el("article", "tile");
  tile.dataset.id = item.id;
  tile.dataset.pos = position;
  const img = el("img");
  img.alt = `iteration ${item.ref}`;
  img.decoding = "async";
  img.src = withToken(`/thumb/${item.id}`);
  img.addEventListener("error", () => { tile.classList.add("unreadable"); tile.title = "the recording could not be read"; });
  tile.append(img);
  const caption = el("div", "caption");
  const ref = el("span", "ref", shortRef(item));
  ref.title = item.ref;
  caption.append(ref, el("span", "muted", `id ${item.id}`));
  tile.append(caption, el("div", "badges"), el("div", "note"));
  const actions = el("div", "tile-actions");
  const valid = el("button", "mark-valid", "✓");
  valid.title = "valid (v)";
  valid.addEventListener("click", (e) => { e.stopPropagation(); setFocus(position); mark([item.id], "valid"); });
  const invalid = el("button", "mark-invalid", "✗");
  invalid.title = "invalid (i)";
  invalid.addEventListener("click", (e) => { e.stopPropagation(); setFocus(position); mark([item.id], "invalid"); });
  actions.append(valid, invalid);
  tile.append(actions);
  tile.addEventListener("click", () => setFocus(position));
  tile.addEventListener("dblclick", () => { setFocus(position); openSheet(); });
  tile.addEventListener("mouseenter", () => showDetails(item.id));
  tile.addEventListener("mouseleave", () => { if (focused()) showDetails(focused().id); });
  fillTile(tile, item);
  return tile;
}

function fillTile(tile, item) {
  tile.classList.remove("valid", "invalid", "unreviewed");
  tile.classList.add(stateOf(item));
  tile.dataset.state = stateOf(item);
  const badges = tile.querySelector(".badges");
  badges.replaceChildren(autoBadge(item), stateBadge(item));
  const note = state.notes[item.id];
  tile.querySelector(".note").textContent = note ? `✎ ${note}` : (item.review && item.review.note ? `“${item.review.note}”` : "");
}

function tileOf(id) { return document.querySelector(`.tile[data-id="${id}"]`); }

function renderGrid() {
  const grid = $("grid");
  grid.replaceChildren(...state.items.map((item, pos) => buildTile(item, pos)));
  $("pageinfo").textContent = `page ${state.page + 1} / ${state.pages}`;
  $("prev").disabled = state.page === 0;
  $("next").disabled = state.page >= state.pages - 1;
  setFocus(Math.min(state.focus, Math.max(0, state.items.length - 1)));
}

function renderCounts() {
  const c = state.counts;
  if (!c) return;
  const box = $("counts");
  box.replaceChildren(el("span", "valid", `valid ${c.valid}`), el("span", "invalid", `invalid ${c.invalid}`),
    el("span", "muted", `unreviewed ${c.unreviewed}`), el("span", "muted", `of ${state.total}`));
}

function updateItems(items) {
  for (const fresh of items || []) {
    const pos = state.items.findIndex((it) => it.id === fresh.id);
    if (pos < 0) continue;
    state.items[pos] = fresh;
    const tile = tileOf(fresh.id);
    if (tile) fillTile(tile, fresh);
    if (pos === state.focus) showDetails(fresh.id);
  }
}

function noteReviews(ids) {
  for (const rid of ids) state.lastReview = Math.max(state.lastReview, rid || 0);
}

async function loadPage(page, focus = 0) {
  try {
    const data = await api(`/api/page?page=${page}`);
    state.page = data.page; state.pages = data.pages; state.total = data.total; state.items = data.items;
    state.counts = data.counts; state.focus = focus === "last" ? data.items.length - 1 : focus;
    state.lastReview = Math.max(state.lastReview, data.last_review_id);
    $("selection").textContent = `${data.selection} · reviewing as ${data.author}`;
    const url = new URL(location.href);
    url.searchParams.set("page", String(data.page + 1));
    history.replaceState(null, "", url);
    renderGrid();
    renderCounts();
    status(`${data.total} iterations, ${data.per_page} per page · ? for keys`);
  } catch (e) {
    status(`cannot load page ${page + 1}: ${e.message}`, true);
  }
}

function setFocus(pos) {
  if (!state.items.length) return;
  pos = Math.max(0, Math.min(pos, state.items.length - 1));
  const old = document.querySelector(".tile.focus");
  if (old) old.classList.remove("focus");
  state.focus = pos;
  const tile = document.querySelector(`.tile[data-pos="${pos}"]`);
  if (tile) {
    tile.classList.add("focus");
    tile.scrollIntoView({block: "nearest"});
  }
  const item = state.items[pos];
  $("note-input").value = state.notes[item.id] || "";
  showDetails(item.id);
  if (!$("sheet-overlay").hidden) openSheet();
}

function focused() { return state.items[state.focus]; }

function columns() {
  const tiles = document.querySelectorAll(".tile");
  if (tiles.length < 2) return 1;
  const top = tiles[0].offsetTop;
  let n = 0;
  for (const t of tiles) { if (t.offsetTop !== top) break; n += 1; }
  return Math.max(1, n);
}

let detailsTimer = null;
let detailsFor = null;  // the iteration the panel shows: a late answer for another one is dropped
function showDetails(id) {
  clearTimeout(detailsTimer);
  const item = state.items.find((it) => it.id === id);
  if (!item) return;
  detailsFor = id;
  $("side-title").textContent = `${item.ref}  (id ${item.id})`;
  $("side-badges").replaceChildren(autoBadge(item), document.createTextNode(" "), stateBadge(item));
  const key = `${id}:${item.review ? item.review.id : 0}`;
  const cached = state.details[id];
  if (cached && cached.key === key) { fillDetails(cached.data); return; }
  $("attributes").replaceChildren();
  $("history").replaceChildren();
  detailsTimer = setTimeout(async () => {
    try {
      const data = await api(`/api/iteration/${id}`);
      state.details[id] = {key, data};
      if (detailsFor === id) fillDetails(data);
    } catch (e) {
      if (detailsFor !== id) return;
      $("attributes").replaceChildren();
      $("history").replaceChildren(el("li", "", `cannot read this iteration: ${e.message}`));
    }
  }, 120);
}

function fillDetails(data) {
  const rows = data.attributes.filter(([k]) => !k.startsWith("review #")).map(([k, v]) => {
    const tr = el("tr");
    tr.append(el("td", "", k), el("td", "", v));
    return tr;
  });
  $("attributes").replaceChildren(...rows);
  const history = data.history.map((r) => el("li", "",
    `#${r.id} ${r.verdict} by ${r.author} (${r.source}) ${r.created_at.replace("T", " ").slice(0, 19)}` +
    (r.note ? ` — ${r.note}` : "")));
  $("history").replaceChildren(...(history.length ? history : [el("li", "muted", "no verdict yet")]));
}

async function mark(ids, verdict, label) {
  ids = ids.filter((id) => !(tileOf(id) && tileOf(id).classList.contains("pending")));
  if (!ids.length) return;
  const notes = {};
  for (const id of ids) if (state.notes[id]) notes[id] = state.notes[id];
  ids.forEach((id) => tileOf(id) && tileOf(id).classList.add("pending"));
  state.busy += 1;
  try {
    const data = await api("/api/verdict", {ids, verdict, notes});
    for (const id of ids) delete state.notes[id];
    const pairs = Object.entries(data.review_ids).map(([iteration, review]) => [Number(iteration), review]);
    noteReviews(pairs.map((p) => p[1]));
    state.undo.push({label: label || `${verdict} for ${ids.length === 1 ? "id " + ids[0] : ids.length + " iterations"}`, pairs});
    updateItems(data.items);
    state.counts = data.counts; renderCounts();
    status(`recorded ${label || verdict + " for " + (ids.length === 1 ? data.items[0].ref : ids.length + " iterations")}`);
  } catch (e) {
    status(`not recorded: ${e.message}`, true);
  } finally {
    state.busy -= 1;
    ids.forEach((id) => tileOf(id) && tileOf(id).classList.remove("pending"));
  }
}

function markFocused(verdict) {
  const item = focused();
  if (!item) return;
  mark([item.id], verdict);
  if (state.focus < state.items.length - 1) setFocus(state.focus + 1);
}

function markPageValid() {
  const ids = state.items.filter((it) => it.verdict !== "invalid" && !(it.verdict === "valid" && it.source === "person"))
    .map((it) => it.id);
  const kept = state.items.filter((it) => it.verdict === "invalid").length;
  if (!ids.length) { status("nothing on this page to mark valid"); return; }
  mark(ids, "valid", `valid for ${ids.length} iterations of page ${state.page + 1} (${kept} invalid kept)`);
}

async function undoLast() {
  const action = state.undo.pop();
  if (!action) { status("nothing to undo on this page"); return; }
  try {
    const data = await api("/api/undo", {undo: action.pairs});
    updateItems(data.items);
    state.counts = data.counts; renderCounts();
    const skipped = data.conflicts.length ? ` · not undone (reviewed by someone else since): id ${data.conflicts.join(", ")}` : "";
    status(`undone: ${action.label}${skipped}`, data.conflicts.length > 0);
  } catch (e) {
    state.undo.push(action);
    status(`undo failed: ${e.message}`, true);
  }
}

function editNote() {
  const input = $("note-input");
  input.focus();
  input.select();
}

function keepNote() {
  const item = focused();
  if (!item) return;
  const text = $("note-input").value.trim();
  if (text) state.notes[item.id] = text; else delete state.notes[item.id];
  fillTile(tileOf(item.id), item);
  $("note-input").blur();
  status(text ? `note kept for ${item.ref}: saved with its next verdict` : "note cleared");
}

function openSheet() {
  const item = focused();
  if (!item) return;
  const overlay = $("sheet-overlay");
  const img = $("sheet-img");
  const key = `${item.id}:${item.review ? item.review.id : 0}`;
  overlay.hidden = false;
  if (img.dataset.key === key) return;
  img.dataset.key = key;
  $("sheet-wait").hidden = false;
  img.onload = () => { $("sheet-wait").hidden = true; };
  img.onerror = () => { $("sheet-wait").textContent = "the contact sheet could not be drawn (unreadable recording?)"; };
  img.src = withToken(`/sheet/${item.id}?r=${item.review ? item.review.id : 0}`);
}

function closeOverlays() {
  $("sheet-overlay").hidden = true;
  $("help").hidden = true;
}

function gotoPage(page, focus = 0) {
  if (page < 0 || page >= state.pages) { status(page < 0 ? "this is the first page" : "this is the last page"); return; }
  state.details = {};
  loadPage(page, focus);
}

function onKey(e) {
  if (e.target === $("note-input")) {
    if (e.key === "Enter") { e.preventDefault(); keepNote(); }
    if (e.key === "Escape") { e.preventDefault(); $("note-input").value = state.notes[focused().id] || ""; $("note-input").blur(); }
    return;
  }
  if (e.ctrlKey || e.metaKey || e.altKey) return;
  const overlayOpen = !$("sheet-overlay").hidden || !$("help").hidden;
  const cols = columns();
  const handlers = {
    ArrowLeft: () => setFocus(state.focus - 1),
    ArrowRight: () => setFocus(state.focus + 1),
    ArrowUp: () => setFocus(state.focus - cols),
    ArrowDown: () => setFocus(state.focus + cols),
    Home: () => setFocus(0),
    End: () => setFocus(state.items.length - 1),
    PageDown: () => gotoPage(state.page + 1),
    PageUp: () => gotoPage(state.page - 1),
    v: () => markFocused("valid"),
    i: () => markFocused("invalid"),
    V: () => markPageValid(),
    I: () => markFocused("invalid"),
    n: () => { closeOverlays(); editNote(); },
    u: () => undoLast(),
    Enter: () => (overlayOpen ? closeOverlays() : openSheet()),
    o: () => openSheet(),
    Escape: () => closeOverlays(),
    "?": () => { $("help").hidden = !$("help").hidden; },
  };
  const handler = handlers[e.key];
  if (!handler) return;
  e.preventDefault();
  handler();
}

async function poll() {
  try {
    const data = await api(`/api/changes?since=${state.lastReview}`);
    state.lastReview = Math.max(state.lastReview, data.last_review_id);
    if (data.items.length) {
      updateItems(data.items);
      if (data.counts) { state.counts = data.counts; renderCounts(); }
    }
  } catch (_e) {
    status("the review server does not answer (stopped?); verdicts cannot be recorded", true);
  } finally {
    setTimeout(poll, POLL_MS);
  }
}

document.addEventListener("keydown", onKey);
$("prev").addEventListener("click", () => gotoPage(state.page - 1));
$("next").addEventListener("click", () => gotoPage(state.page + 1));
$("page-valid").addEventListener("click", markPageValid);
$("undo").addEventListener("click", undoLast);
$("help-button").addEventListener("click", () => { $("help").hidden = !$("help").hidden; });
$("open-sheet").addEventListener("click", openSheet);
$("sheet-overlay").addEventListener("click", closeOverlays);
$("help").addEventListener("click", closeOverlays);
$("note-input").addEventListener("change", keepNote);
window.addEventListener("beforeunload", (e) => { if (state.busy) { e.preventDefault(); e.returnValue = ""; } });

loadPage(START_PAGE).then(() => setTimeout(poll, POLL_MS));
