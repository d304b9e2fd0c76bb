// The crestrl run viewer (crestrl.drawing.viewer): plays the trajectory embedded in this page.
// No network, no server: everything it draws is in the JSON of #crestrl-data.
"use strict";
(function () {
  const errors = [];
  function report(message) {
    errors.push(String(message));
    const box = document.getElementById("errors");
    if (box) {
      box.hidden = false;
      box.textContent = "Error: " + errors.join("; ");
    }
  }
  window.addEventListener("error", (e) => report(e.message));

  const data = JSON.parse(document.getElementById("crestrl-data").textContent);

  function bytes(b64) {
    const text = atob(b64);
    const out = new Uint8Array(text.length);
    for (let i = 0; i < text.length; i++) out[i] = text.charCodeAt(i);
    return out;
  }
  function float64(b64) {
    return new Float64Array(bytes(b64).buffer); // little-endian, as written
  }
  function int8(b64) {
    return new Int8Array(bytes(b64).buffer);
  }

  const T = data.steps.length;
  const N = data.kinds.length;
  const box = data.box;
  const positions = float64(data.positions); // (T, N, 2)
  const states = int8(data.states); // (T, N)
  const diameters = float64(data.diameters);
  const lut = bytes(data.lut); // 256 x RGB
  const fields = {};
  for (const name of ["sdf1", "c3a"]) {
    const f = data.fields[name];
    if (f) fields[name] = Object.assign({}, f, { levels: bytes(f.levels) });
  }

  // ------------------------------------------------------------------ colours
  function rgb(hex) {
    return [1, 3, 5].map((i) => parseInt(hex.slice(i, i + 2), 16));
  }
  const fill = {};
  const pale = {};
  for (const [kind, hex] of Object.entries(data.colours)) {
    const c = rgb(hex);
    fill[kind] = hex;
    pale[kind] = "rgb(" + c.map((v) => Math.floor((v + 255) / 2)).join(",") + ")";
  }

  // ------------------------------------------------------------------ field images
  const imageCache = new Map();
  function fieldImage(name, k) {
    const key = name + ":" + k;
    if (imageCache.has(key)) return imageCache.get(key);
    const f = fields[name];
    const [ny, nx] = f.shape;
    const canvas = document.createElement("canvas");
    canvas.width = nx;
    canvas.height = ny;
    const ctx = canvas.getContext("2d");
    const img = ctx.createImageData(nx, ny);
    const offset = k * nx * ny;
    for (let p = 0; p < nx * ny; p++) {
      const level = f.levels[offset + p];
      img.data[4 * p] = lut[3 * level];
      img.data[4 * p + 1] = lut[3 * level + 1];
      img.data[4 * p + 2] = lut[3 * level + 2];
      img.data[4 * p + 3] = 255;
    }
    ctx.putImageData(img, 0, 0);
    if (imageCache.size > 8) imageCache.delete(imageCache.keys().next().value);
    imageCache.set(key, canvas);
    return canvas;
  }

  // ------------------------------------------------------------------ state
  const canvas = document.getElementById("box");
  const ctx = canvas.getContext("2d");
  const available = ["sdf1", "c3a"].filter((n) => fields[n]);
  let frame = 0;
  let field = fields.c3a ? "c3a" : fields.sdf1 ? "sdf1" : "none";
  let playing = false;
  let fps = 30;
  let drawn = [];
  let draws = 0;

  function fieldIndex(name, t) {
    if (name === "sdf1") return 0;
    if (name === "c3a") return fields.c3a.frame[t];
    return -1;
  }

  function draw() {
    const css = canvas.clientWidth || 480;
    const ratio = window.devicePixelRatio || 1;
    const side = Math.max(1, Math.round(css * ratio));
    if (canvas.width !== side) {
      canvas.width = side;
      canvas.height = side;
    }
    const s = side / box;
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#ebebeb";
    ctx.fillRect(0, 0, side, side);
    const k = field === "none" ? -1 : fieldIndex(field, frame);
    if (k >= 0) {
      const f = fields[field];
      const [ny, nx] = f.shape;
      const h = f.spacing;
      // node (ix, iy) sits at (ix h, iy h); image row 0 is the top row of nodes
      ctx.imageSmoothingEnabled = true;
      ctx.save();
      ctx.beginPath();
      ctx.rect(0, 0, side, side);
      ctx.clip();
      ctx.drawImage(
        fieldImage(field, k),
        -0.5 * h * s,
        (box - (ny - 1) * h - 0.5 * h) * s,
        nx * h * s,
        ny * h * s,
      );
      ctx.restore();
    }
    const base = frame * N;
    const line = Math.max(1, 0.08 * s * Math.min(...diameters));
    drawn = new Array(N).fill(null);
    for (let i = 0; i < N; i++) {
      const st = states[base + i];
      const kind = data.kinds[i];
      if (kind !== data.placode && st === data.removed) continue;
      const x = positions[2 * (base + i)];
      const y = positions[2 * (base + i) + 1];
      const arrived = kind !== data.placode && st !== data.moving;
      ctx.beginPath();
      ctx.arc(x * s, (box - y) * s, (diameters[i] / 2) * s - line / 2, 0, 2 * Math.PI);
      ctx.fillStyle = arrived ? pale[kind] : fill[kind];
      ctx.fill();
      ctx.lineWidth = line;
      ctx.strokeStyle = arrived ? "#ffffff" : "#141414";
      ctx.stroke();
      drawn[i] = [x, y];
    }
    draws += 1;
    showFrameText();
  }

  // ------------------------------------------------------------------ panel
  const slider = document.getElementById("slider");
  const where = document.getElementById("where");
  const playButton = document.getElementById("play");
  const measureRows = [];

  function format(value, digits) {
    if (value === null || value === undefined) return "n/a";
    return digits === 0 ? String(Math.round(value)) : value.toFixed(digits);
  }

  function showFrameText() {
    slider.value = String(frame);
    const step = data.steps[frame];
    const time = step * data.dt;
    where.textContent =
      "step " + step + "  (t = " + time.toFixed(2) + ")  \u00b7  frame " + (frame + 1) +
      " of " + T;
    const nc = data.kinds.filter((k) => k !== data.placode).length;
    for (const row of measureRows) {
      let text = format(row.m.values[frame], row.m.digits);
      if (row.m.key === "arrived") text += " / " + nc;
      if (row.m.key === "arrived_leaders" || row.m.key === "arrived_followers") {
        const kind = row.m.key === "arrived_leaders" ? 0 : 1;
        text += " / " + data.kinds.filter((k) => k === kind).length;
      }
      row.cell.textContent = text;
    }
    const note = document.getElementById("field-note");
    if (field === "none") note.textContent = "No background.";
    else {
      const f = fields[field];
      let text = data.fields.notes[field] + "; colour: " + f.scale + " (viridis).";
      if (field === "c3a") {
        const k = f.frame[frame];
        if (k < 0) text += " No C3a frame stored yet at this step.";
        else {
          // enough digits to tell the ends apart: C3a fills the box toward a uniform 1
          let d = 3;
          while (d < 8 && f.min[k].toPrecision(d) === f.max[k].toPrecision(d)) d++;
          text += " Shown: the frame stored at step " + f.stored_steps[k] + " (range " +
            f.min[k].toPrecision(d) + " to " + f.max[k].toPrecision(d) + ").";
        }
      }
      note.textContent = text;
    }
  }

  function buildPanel() {
    document.getElementById("source").textContent =
      (data.source ? data.source : "") +
      (data.scenario ? "  \u00b7  scenario " + data.scenario.name + ": " +
        data.scenario.description : "");
    slider.max = String(T - 1);
    const speed = document.getElementById("speed");
    for (const v of [5, 15, 30, 60, 120, 240, 480]) {
      const o = document.createElement("option");
      o.value = String(v);
      o.textContent = v + " frames/s";
      if (v === fps) o.selected = true;
      speed.appendChild(o);
    }
    speed.addEventListener("change", () => { fps = Number(speed.value); });
    const group = document.getElementById("background");
    for (const [name, label] of [["sdf1", "Sdf1"], ["c3a", "C3a"], ["none", "none"]]) {
      const id = "field-" + name;
      const wrap = document.createElement("label");
      const input = document.createElement("input");
      input.type = "radio";
      input.name = "field";
      input.id = id;
      input.value = name;
      input.checked = name === field;
      input.disabled = name !== "none" && !fields[name];
      if (input.disabled) {
        wrap.className = "off";
        wrap.title = data.fields.notes[name];
      }
      input.addEventListener("change", () => api.setField(name));
      wrap.appendChild(input);
      wrap.appendChild(document.createTextNode(" " + label));
      group.appendChild(wrap);
    }
    const missing = ["sdf1", "c3a"].filter((n) => !fields[n]);
    if (missing.length) {
      const p = document.createElement("p");
      p.className = "note";
      p.textContent = missing.map((n) => (n === "sdf1" ? "Sdf1 " : "C3a ") +
        data.fields.notes[n]).join(" ");
      group.appendChild(p);
    }
    const body = document.querySelector("#measures tbody");
    for (const m of data.measures) {
      const tr = document.createElement("tr");
      const name = document.createElement("td");
      name.textContent = m.label;
      name.title = m.help;
      const cell = document.createElement("td");
      tr.appendChild(name);
      tr.appendChild(cell);
      body.appendChild(tr);
      measureRows.push({ m, cell });
    }
    const legend = document.getElementById("legend");
    const kindsPresent = new Set(data.kinds);
    const names = { 0: "leader", 1: "follower", 2: "placode" };
    for (const kind of [0, 1, 2]) {
      if (!kindsPresent.has(kind)) continue;
      const item = document.createElement("span");
      item.innerHTML = '<span class="dot"></span>';
      item.firstChild.style.background = fill[kind];
      item.appendChild(document.createTextNode(names[kind]));
      legend.appendChild(item);
    }
    // what arrival looks like in this run: cells that stay (pale) or that leave the box
    let stays = false;
    let leaves = false;
    for (let p = 0; p < states.length; p++) {
      if (data.kinds[p % N] === data.placode) continue;
      if (states[p] === data.removed) leaves = true;
      else if (states[p] !== data.moving) stays = true;
    }
    if (stays) {
      const arrivedItem = document.createElement("span");
      arrivedItem.innerHTML = '<span class="dot"></span>';
      arrivedItem.firstChild.style.background = pale[[...kindsPresent][0]];
      arrivedItem.firstChild.style.borderColor = "#ffffff";
      arrivedItem.firstChild.style.boxShadow = "0 0 0 1px #999";
      arrivedItem.appendChild(document.createTextNode("arrived (pale, white outline)"));
      legend.appendChild(arrivedItem);
    }
    if (leaves) {
      const removedItem = document.createElement("span");
      removedItem.textContent = "arrived cells leave the box (not drawn)";
      legend.appendChild(removedItem);
    }
    document.getElementById("about").textContent =
      "Box " + box + " \u00d7 " + box + ", dt = " + data.dt + ". " +
      (data.stride > 1 ? "Every " + data.stride + "th frame of the file's " +
        data.file_frames + " (and the last) is shown. " : "All " + data.file_frames +
        " frames of the file are shown. ") +
      "Hover a measure's name for what it means. Keys: space plays or pauses, arrows step.";
  }

  // ------------------------------------------------------------------ playback
  let last = null;
  let carry = 0;
  function tick(now) {
    if (!playing) return;
    if (last !== null) {
      carry += ((now - last) / 1000) * fps;
      const advance = Math.floor(carry);
      if (advance > 0) {
        carry -= advance;
        if (frame + advance >= T - 1) {
          frame = T - 1;
          draw();
          api.pause();
          return;
        }
        frame += advance;
        draw();
      }
    }
    last = now;
    requestAnimationFrame(tick);
  }

  const api = {
    version: 1,
    nFrames: T,
    nParticles: N,
    steps: data.steps.slice(),
    box: box,
    fields: available.concat(["none"]),
    errors: errors,
    get frame() { return frame; },
    get step() { return data.steps[frame]; },
    get playing() { return playing; },
    get field() { return field; },
    get draws() { return draws; },
    goto(k) {
      if (!Number.isInteger(k) || k < 0 || k >= T) {
        throw new RangeError("frame " + k + " is not in 0.." + (T - 1));
      }
      frame = k;
      draw();
      return data.steps[frame];
    },
    positions() {
      return drawn.map((p) => (p === null ? null : p.slice()));
    },
    play() {
      if (playing) return;
      if (frame >= T - 1) frame = 0;
      playing = true;
      last = null;
      carry = 0;
      playButton.textContent = "Pause";
      requestAnimationFrame(tick);
    },
    pause() {
      playing = false;
      playButton.textContent = "Play";
    },
    setField(name) {
      if (name !== "none" && !fields[name]) {
        throw new Error("field " + name + " is not available: " + data.fields.notes[name]);
      }
      field = name;
      const input = document.getElementById("field-" + name);
      if (input) input.checked = true;
      draw();
    },
    measures() {
      const out = {};
      for (const m of data.measures) out[m.key] = m.values[frame];
      return out;
    },
  };
  window.crestrlViewer = api;

  buildPanel();
  playButton.addEventListener("click", () => (playing ? api.pause() : api.play()));
  document.getElementById("back").addEventListener("click", () => {
    api.pause();
    api.goto(Math.max(0, frame - 1));
  });
  document.getElementById("next").addEventListener("click", () => {
    api.pause();
    api.goto(Math.min(T - 1, frame + 1));
  });
  slider.addEventListener("input", () => {
    api.pause();
    api.goto(Number(slider.value));
  });
  document.addEventListener("keydown", (e) => {
    if (e.target && e.target.tagName === "SELECT") return;
    if (e.key === " ") {
      e.preventDefault();
      playing ? api.pause() : api.play();
    } else if (e.key === "ArrowRight" && e.target === document.body) {
      api.pause();
      api.goto(Math.min(T - 1, frame + 1));
    } else if (e.key === "ArrowLeft" && e.target === document.body) {
      api.pause();
      api.goto(Math.max(0, frame - 1));
    }
  });
  if (window.ResizeObserver) new ResizeObserver(() => draw()).observe(canvas);
  draw();
})();
