// vitagloc live view: follows /events (server-sent events) and draws the fleet on a canvas.
// No build step, no libraries. window.vitaglocView exposes what the page holds (tests, bench).
"use strict";

(function () {
  const COLORS = ["#1e88e5", "#e53935", "#43a047", "#fb8c00", "#8e24aa", "#00acc1",
    "#6d4c41", "#3949ab", "#c0ca33", "#d81b60", "#00897b", "#5e35b1"];
  const TRAIL_MAX = 1500;
  const FIX_SHOWN_S = 10;      // a fix stays on the map this long (page clock)
  const STALE_S = 3;           // no status for this long: the row is greyed
  const canvas = document.getElementById("map");
  const ctx = canvas.getContext("2d");
  const tbody = document.querySelector("#robots tbody");
  const conn = document.getElementById("conn");
  const statsEl = document.getElementById("stats");

  const view = {
    robots: {},       // name → {pose, trail, fixes, status, statusAt, color, row}
    markers: [],
    seq: 0,
    framesApplied: 0,
    snapshots: 0,
    gaps: 0,
    drawn: 0,         // animation frames drawn since load
    fps: 0,           // drawn per second over the last second
    updatesPerSecond: 0,
  };
  window.vitaglocView = view;

  let camera = null;  // {cx, cy, scale}: metres at the canvas centre, pixels per metre
  let colorIndex = 0;

  const byName = (a, b) => a.localeCompare(b, "en", { numeric: true });

  function robot(name) {
    let r = view.robots[name];
    if (!r) {
      r = { pose: null, trail: [], fixes: [], status: null, statusAt: null, drivers: {},
        color: COLORS[colorIndex++ % COLORS.length], row: null };
      view.robots[name] = r;
    }
    return r;
  }

  function apply(name, d, now) {
    const r = robot(name);
    if (d.pose) r.pose = d.pose;
    if (d.trail) {
      for (const p of d.trail) r.trail.push(p);
      if (r.trail.length > TRAIL_MAX) r.trail.splice(0, r.trail.length - TRAIL_MAX);
    }
    if (d.fixes) for (const f of d.fixes) r.fixes.push({ ...f, at: now });
    if (d.status) { r.status = d.status; r.statusAt = now - (d.status_age || 0) * 1000; }
    if (d.drivers) r.drivers = d.drivers;
  }

  function onSnapshot(ev) {
    const s = JSON.parse(ev.data);
    const now = performance.now();
    view.robots = {};
    colorIndex = 0;
    tbody.textContent = "";
    view.markers = s.map || [];
    for (const name of Object.keys(s.robots).sort(byName)) apply(name, s.robots[name], now);
    view.seq = s.seq;
    view.snapshots += 1;
    if (!camera) fit();
  }

  let updatesThisSecond = 0;
  function onFrame(ev) {
    const f = JSON.parse(ev.data);
    if (f.seq <= view.seq) return;            // already in the snapshot
    if (f.seq !== view.seq + 1) view.gaps += f.seq - view.seq - 1;
    view.seq = f.seq;
    const now = performance.now();
    if (f.map) view.markers = f.map;
    for (const name of Object.keys(f.robots)) apply(name, f.robots[name], now);
    view.framesApplied += 1;
    updatesThisSecond += 1;
    if (!camera) fit();
  }

  function connect() {
    const es = new EventSource("events");
    es.addEventListener("snapshot", onSnapshot);
    es.addEventListener("frame", onFrame);
    es.onopen = () => { conn.textContent = "live"; conn.className = "ok"; };
    es.onerror = () => { conn.textContent = "reconnecting…"; conn.className = "bad"; };
  }

  // ---------------------------------------------------------------- view geometry
  function bounds() {
    let x0 = Infinity, y0 = Infinity, x1 = -Infinity, y1 = -Infinity;
    const add = (x, y) => { x0 = Math.min(x0, x); y0 = Math.min(y0, y); x1 = Math.max(x1, x); y1 = Math.max(y1, y); };
    for (const m of view.markers) add(m[1], m[2]);
    for (const r of Object.values(view.robots)) if (r.pose) add(r.pose.x, r.pose.y);
    if (!isFinite(x0)) return null;
    return [x0 - 1, y0 - 1, x1 + 1, y1 + 1];
  }

  function fit() {
    const b = bounds();
    if (!b) return;
    const w = canvas.clientWidth, h = canvas.clientHeight;
    const scale = Math.min(w / Math.max(b[2] - b[0], 1), h / Math.max(b[3] - b[1], 1));
    camera = { cx: (b[0] + b[2]) / 2, cy: (b[1] + b[3]) / 2, scale: scale };
  }

  function toPx(x, y) {
    return [canvas.width / 2 / devicePixelRatio + (x - camera.cx) * camera.scale,
      canvas.height / 2 / devicePixelRatio - (y - camera.cy) * camera.scale];
  }

  // ---------------------------------------------------------------- drawing
  function ellipse(pose) {
    // 2σ ellipse of the x-y covariance [xx, xy, yy]
    const [a, b, c] = pose.cov;
    const tr = (a + c) / 2, det = Math.sqrt(Math.max(((a - c) / 2) ** 2 + b * b, 0));
    const l1 = Math.max(tr + det, 0), l2 = Math.max(tr - det, 0);
    const angle = Math.abs(b) < 1e-15 && a >= c ? 0 : Math.atan2(l1 - a, b);
    return [2 * Math.sqrt(l1), 2 * Math.sqrt(l2), angle];
  }

  function drawMarkers() {
    ctx.fillStyle = "#455a64";
    ctx.font = "10px system-ui";
    const s = Math.max(3, 0.15 * camera.scale);
    for (const m of view.markers) {
      const [px, py] = toPx(m[1], m[2]);
      ctx.save();
      ctx.translate(px, py);
      ctx.rotate(-m[3]);
      ctx.fillRect(-s / 2, -s / 2, s, s);
      ctx.restore();
      if (camera.scale > 12) ctx.fillText(m[0], px + s, py - s);
    }
  }

  function drawRobot(name, r, now) {
    if (r.trail.length > 1) {
      ctx.strokeStyle = r.color;
      ctx.globalAlpha = 0.55;
      ctx.lineWidth = 1.5;
      ctx.beginPath();
      let [px, py] = toPx(r.trail[0][0], r.trail[0][1]);
      ctx.moveTo(px, py);
      for (let i = 1; i < r.trail.length; i++) {
        [px, py] = toPx(r.trail[i][0], r.trail[i][1]);
        ctx.lineTo(px, py);
      }
      ctx.stroke();
      ctx.globalAlpha = 1;
    }
    r.fixes = r.fixes.filter((f) => now - f.at < FIX_SHOWN_S * 1000);
    for (const f of r.fixes) {
      const [px, py] = toPx(f.x, f.y);
      ctx.globalAlpha = 1 - (now - f.at) / (FIX_SHOWN_S * 1000);
      if (f.verdict === "gated") {
        ctx.strokeStyle = "#d32f2f";
        ctx.lineWidth = 2;
        ctx.beginPath();
        ctx.moveTo(px - 4, py - 4); ctx.lineTo(px + 4, py + 4);
        ctx.moveTo(px - 4, py + 4); ctx.lineTo(px + 4, py - 4);
        ctx.stroke();
      } else {
        ctx.fillStyle = f.verdict === "used" ? "#2e7d32" : "#9e9e9e";
        ctx.beginPath();
        ctx.arc(px, py, 3, 0, 2 * Math.PI);
        ctx.fill();
      }
    }
    ctx.globalAlpha = 1;
    const p = r.pose;
    if (!p) return;
    const [px, py] = toPx(p.x, p.y);
    let outline = null;
    if (p.cov) {
      const [s1, s2, angle] = ellipse(p);
      outline = () => {
        ctx.beginPath();
        ctx.ellipse(px, py, Math.max(s1 * camera.scale, 1), Math.max(s2 * camera.scale, 1), -angle, 0, 2 * Math.PI);
      };
      ctx.fillStyle = r.color + "33";
      outline();
      ctx.fill();
    }
    const size = Math.max(6, 0.35 * camera.scale);
    ctx.save();
    ctx.translate(px, py);
    ctx.rotate(-p.yaw);
    ctx.fillStyle = r.color;
    ctx.strokeStyle = "#000";
    ctx.lineWidth = 1;
    ctx.beginPath();
    ctx.moveTo(size, 0);
    ctx.lineTo(-size * 0.6, size * 0.55);
    ctx.lineTo(-size * 0.6, -size * 0.55);
    ctx.closePath();
    ctx.fill();
    ctx.stroke();
    ctx.restore();
    if (outline) {  // over the robot's mark: a small ellipse must still show
      ctx.strokeStyle = "#000";
      ctx.lineWidth = 1.5;
      outline();
      ctx.stroke();
    }
    ctx.fillStyle = "#000";
    ctx.font = "bold 11px system-ui";
    ctx.fillText(name, px + size, py + size + 8);
  }

  function cell(tr, i) {
    while (tr.children.length <= i) tr.appendChild(document.createElement("td"));
    return tr.children[i];
  }

  function sensorCell(td, s) {
    if (!s) { td.textContent = "–"; td.className = ""; return; }
    td.textContent = s.age === null ? "none" : s.age.toFixed(1);
    td.className = s.silent ? "silent" : "";
  }

  function drawTable(now) {
    const names = Object.keys(view.robots).sort(byName);
    let added = false;
    for (const name of names) {
      const r = view.robots[name];
      if (!r.row) {
        r.row = document.createElement("tr");
        r.row.dataset.robot = name;
        const sw = document.createElement("span");
        sw.style.background = r.color;
        cell(r.row, 0).className = "swatch";
        cell(r.row, 0).appendChild(sw);
        cell(r.row, 1).textContent = name;
        added = true;
      }
      const st = r.status;
      const stale = r.statusAt === null || now - r.statusAt > STALE_S * 1000;
      r.row.className = stale ? "stale" : "";
      cell(r.row, 2).textContent = st ? (st.state || "?") + (stale ? " (no status)" : "") : "no status";
      cell(r.row, 3).textContent = r.pose ? r.pose.t.toFixed(1) : "–";
      const sensors = st ? st.sensors : {};
      sensorCell(cell(r.row, 4), sensors.odom);
      sensorCell(cell(r.row, 5), sensors.imu);
      sensorCell(cell(r.row, 6), sensors.fix);
      cell(r.row, 7).textContent = st ? st.fixes_used + " / " + st.fixes_gated : "–";
    }
    if (added) for (const name of names) tbody.appendChild(view.robots[name].row);  // in order
  }

  function resize() {
    const w = canvas.clientWidth, h = canvas.clientHeight;
    if (canvas.width !== w * devicePixelRatio || canvas.height !== h * devicePixelRatio) {
      canvas.width = w * devicePixelRatio;
      canvas.height = h * devicePixelRatio;
    }
  }

  let second = performance.now(), drawnThisSecond = 0, lastTable = 0;
  function draw(now) {
    resize();
    ctx.setTransform(devicePixelRatio, 0, 0, devicePixelRatio, 0, 0);
    ctx.clearRect(0, 0, canvas.width, canvas.height);
    if (camera) {
      drawMarkers();
      for (const name of Object.keys(view.robots)) drawRobot(name, view.robots[name], now);
    }
    if (now - lastTable > 250) { drawTable(now); lastTable = now; }
    view.drawn += 1;
    drawnThisSecond += 1;
    if (now - second >= 1000) {
      view.fps = drawnThisSecond * 1000 / (now - second);
      view.updatesPerSecond = updatesThisSecond * 1000 / (now - second);
      drawnThisSecond = 0; updatesThisSecond = 0; second = now;
      statsEl.textContent = Object.keys(view.robots).length + " robots · " +
        view.fps.toFixed(0) + " fps · " + view.updatesPerSecond.toFixed(0) + " updates/s" +
        (view.gaps ? " · " + view.gaps + " frames lost" : "");
    }
    requestAnimationFrame(draw);
  }

  // ---------------------------------------------------------------- pan and zoom
  let drag = null;
  canvas.addEventListener("mousedown", (e) => { drag = [e.clientX, e.clientY]; });
  window.addEventListener("mouseup", () => { drag = null; });
  window.addEventListener("mousemove", (e) => {
    if (!drag || !camera) return;
    camera.cx -= (e.clientX - drag[0]) / camera.scale;
    camera.cy += (e.clientY - drag[1]) / camera.scale;
    drag = [e.clientX, e.clientY];
  });
  canvas.addEventListener("wheel", (e) => {
    if (!camera) return;
    e.preventDefault();
    camera.scale *= e.deltaY < 0 ? 1.15 : 1 / 1.15;
  }, { passive: false });
  document.getElementById("fit").addEventListener("click", fit);

  connect();
  requestAnimationFrame(draw);
})();
