// edgegrasp's grasp viewer: the page's JSON data (#edgegrasp-data) drawn with three.js (global THREE).
// Data (edgegrasp/viz/html_viewer.py): grasps as graspnetAPI's 17 columns, best first; points (float32 x3)
// and colours (uint8 x3) base64; per grasp edges_per_grasp line segments (float32, 2 x 3 each) and a colour.
// Everything is in the camera frame (x right, y down, z forward), metres.
(function () {
  "use strict";
  var body = document.body;
  var statusLine = document.getElementById("status");
  var list = document.getElementById("grasps");
  var details = document.getElementById("details");
  var slider = document.getElementById("shown");
  var shownCount = document.getElementById("shown-count");
  var view = document.getElementById("view");

  function fail(message) {
    statusLine.textContent = message;
    body.dataset.state = "error";
  }

  var data;
  try {
    data = JSON.parse(document.getElementById("edgegrasp-data").textContent);
  } catch (e) {
    fail("the page's data cannot be read: " + e);
    return;
  }

  function decode(b64, Type) {
    var bin = atob(b64);
    var bytes = new Uint8Array(bin.length);
    for (var i = 0; i < bin.length; i++) bytes[i] = bin.charCodeAt(i);
    return new Type(bytes.buffer);
  }

  var grasps = data.grasps;
  var n = grasps.length;
  var columns = data.columns;
  var graspColors = decode(data.grasp_colors, Uint8Array);
  var shown = Math.min(data.shown, n);
  var selected = -1;
  var grippers = [];  // one LineSegments per grasp (none without WebGL)

  function hex(i) {
    var c = (graspColors[3 * i] << 16) | (graspColors[3 * i + 1] << 8) | graspColors[3 * i + 2];
    return "#" + ("000000" + c.toString(16)).slice(-6);
  }

  // ------------------------------------------------------------------ the list and the numbers
  var rows = [];
  for (var i = 0; i < n; i++) {
    var li = document.createElement("li");
    var swatch = document.createElement("span");
    swatch.className = "swatch";
    swatch.style.background = hex(i);
    li.appendChild(swatch);
    li.appendChild(document.createTextNode(
      "score " + grasps[i][0].toFixed(3) + " · width " + (grasps[i][1] * 1000).toFixed(1) + " mm"));
    li.dataset.index = String(i);
    li.addEventListener("click", (function (k) { return function () { select(k); }; })(i));
    list.appendChild(li);
    rows.push(li);
  }
  document.getElementById("total").textContent = String(n);
  slider.max = String(n);
  slider.value = String(shown);

  function showDetails(i) {
    if (i < 0) {
      details.textContent = "click a gripper (or a row below) for its 17 numbers";
      return;
    }
    var g = grasps[i];
    var lines = ["grasp " + (i + 1) + " of " + n + " (graspnetAPI's 17 columns, metres)"];
    for (var k = 0; k < columns.length; k++) {
      var name = (columns[k] + "          ").slice(0, 10);
      lines.push(name + (k === 16 ? String(g[k]) : g[k].toFixed(6)));
    }
    details.textContent = lines.join("\n");
  }

  // ------------------------------------------------------------------ three.js
  var renderer;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
  } catch (e) {
    body.dataset.webgl = "none";
    fail("WebGL is not available in this browser (" + e.message + "); the list still works");
    slider.addEventListener("input", function () { setShown(Number(slider.value)); });
    setShown(shown);
    return;
  }
  body.dataset.webgl = "ok";
  renderer.setPixelRatio(window.devicePixelRatio || 1);
  view.appendChild(renderer.domElement);
  var scene = new THREE.Scene();
  scene.background = new THREE.Color(0x1b1d21);
  var camera = new THREE.PerspectiveCamera(data.fov_deg, 1, 0.005, 50);  // the camera's own vertical fov
  camera.up.set(0, -1, 0);  // the image's y points down

  if (data.num_points > 0) {
    var cloud = new THREE.BufferGeometry();
    cloud.setAttribute("position", new THREE.BufferAttribute(decode(data.points, Float32Array), 3));
    cloud.setAttribute("color", new THREE.BufferAttribute(decode(data.colors, Uint8Array), 3, true));
    scene.add(new THREE.Points(cloud, new THREE.PointsMaterial({
      size: 2, sizeAttenuation: false, vertexColors: true })));
  }

  var edges = decode(data.gripper_edges, Float32Array);
  var perGrasp = data.edges_per_grasp * 2 * 3;
  for (var j = 0; j < n; j++) {
    var geometry = new THREE.BufferGeometry();
    geometry.setAttribute("position", new THREE.BufferAttribute(edges.slice(j * perGrasp, (j + 1) * perGrasp), 3));
    var lines = new THREE.LineSegments(geometry, new THREE.LineBasicMaterial({ color: hex(j) }));
    lines.userData.index = j;
    lines.renderOrder = n - j;  // the best drawn last, on top
    scene.add(lines);
    grippers.push(lines);
  }

  // ------------------------------------------------------------------ orbiting around the scene's centre
  var up = new THREE.Vector3(0, -1, 0);
  var home = { target: new THREE.Vector3().fromArray(data.target), position: new THREE.Vector3(0, 0, 0) };
  var target = new THREE.Vector3();
  var orbit = { radius: 1, azimuth: 0, elevation: 0 };
  var forward = new THREE.Vector3();
  var side = new THREE.Vector3();

  function goHome() {
    target.copy(home.target);
    var offset = home.position.clone().sub(target);  // target → camera, the camera at the origin
    if (offset.lengthSq() < 1e-12) offset.set(0, 0, -0.5);
    orbit.radius = offset.length();
    var dir = offset.clone().normalize();
    orbit.elevation = Math.asin(Math.max(-1, Math.min(1, dir.dot(up))));
    forward.copy(dir).addScaledVector(up, -dir.dot(up));
    if (forward.lengthSq() < 1e-12) forward.set(0, 0, -1);
    forward.normalize();
    side.crossVectors(up, forward).normalize();
    orbit.azimuth = 0;
    place();
  }

  function place() {
    var ce = Math.cos(orbit.elevation);
    var offset = new THREE.Vector3()
      .addScaledVector(forward, ce * Math.cos(orbit.azimuth))
      .addScaledVector(side, ce * Math.sin(orbit.azimuth))
      .addScaledVector(up, Math.sin(orbit.elevation))
      .multiplyScalar(orbit.radius);
    camera.position.copy(target).add(offset);
    camera.lookAt(target);
    render();
  }

  function render() { renderer.render(scene, camera); }

  function resize() {
    var w = Math.max(view.clientWidth, 1), h = Math.max(view.clientHeight || window.innerHeight, 1);
    renderer.setSize(w, h);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    render();
  }

  var drag = null;
  renderer.domElement.addEventListener("contextmenu", function (e) { e.preventDefault(); });
  renderer.domElement.addEventListener("pointerdown", function (e) {
    drag = { x: e.clientX, y: e.clientY, x0: e.clientX, y0: e.clientY, pan: e.button === 2 || e.shiftKey };
    renderer.domElement.setPointerCapture(e.pointerId);
  });
  renderer.domElement.addEventListener("pointermove", function (e) {
    if (!drag) return;
    var dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    drag.x = e.clientX; drag.y = e.clientY;
    if (drag.pan) {
      var scale = orbit.radius * 2 * Math.tan(camera.fov * Math.PI / 360) / Math.max(view.clientHeight, 1);
      var right = new THREE.Vector3().setFromMatrixColumn(camera.matrix, 0);
      var camUp = new THREE.Vector3().setFromMatrixColumn(camera.matrix, 1);
      target.addScaledVector(right, -dx * scale).addScaledVector(camUp, dy * scale);
    } else {
      orbit.azimuth -= dx * 0.006;
      orbit.elevation = Math.max(-1.55, Math.min(1.55, orbit.elevation + dy * 0.006));
    }
    place();
  });
  renderer.domElement.addEventListener("pointerup", function (e) {
    var moved = drag && Math.abs(e.clientX - drag.x0) + Math.abs(e.clientY - drag.y0) > 4;
    drag = null;
    if (!moved) pick(e);
  });
  renderer.domElement.addEventListener("wheel", function (e) {
    e.preventDefault();
    orbit.radius = Math.max(0.02, Math.min(20, orbit.radius * Math.exp(e.deltaY * 0.0015)));
    place();
  }, { passive: false });
  renderer.domElement.addEventListener("dblclick", goHome);

  // a click picks the shown grasp whose centre is nearest on the screen (within 16 px)
  function pick(e) {
    var rect = renderer.domElement.getBoundingClientRect();
    var best = -1, bestD = 16 * 16, p = new THREE.Vector3();
    for (var i = 0; i < shown; i++) {
      p.set(grasps[i][13], grasps[i][14], grasps[i][15]).project(camera);
      if (p.z > 1) continue;  // behind the camera
      var sx = (p.x + 1) / 2 * rect.width, sy = (1 - p.y) / 2 * rect.height;
      var d = Math.pow(sx - (e.clientX - rect.left), 2) + Math.pow(sy - (e.clientY - rect.top), 2);
      if (d < bestD) { bestD = d; best = i; }
    }
    select(best);
  }

  window.addEventListener("resize", resize);
  slider.addEventListener("input", function () { setShown(Number(slider.value)); });
  goHome();
  resize();
  // a link may say what to show: #shown=K&select=I (I counted from 1, as the list)
  var wanted = /shown=(\d+)/.exec(location.hash), chosen = /select=(\d+)/.exec(location.hash);
  if (wanted) slider.value = String(Math.min(n, Number(wanted[1])));
  setShown(wanted ? Number(slider.value) : shown);
  if (chosen && Number(chosen[1]) >= 1 && Number(chosen[1]) <= n) select(Number(chosen[1]) - 1);
  body.dataset.state = "ready";
  statusLine.textContent = n + " grasps, " + data.num_points + " points";

  // ------------------------------------------------------------------ shared
  function setShown(k) {
    shown = Math.max(0, Math.min(n, k));
    shownCount.textContent = String(shown);
    body.dataset.shown = String(shown);
    for (var i = 0; i < n; i++) {
      rows[i].classList.toggle("hidden", i >= shown);
      if (grippers.length) grippers[i].visible = i < shown || i === selected;
    }
    if (renderer && grippers.length) render();
  }

  function select(i) {
    if (selected >= 0) {
      rows[selected].classList.remove("selected");
      if (grippers.length) grippers[selected].material.color.set(hex(selected));
    }
    selected = i;
    if (i >= 0) {
      rows[i].classList.add("selected");
      rows[i].scrollIntoView({ block: "nearest" });
      if (grippers.length) {
        grippers[i].material.color.set("#00e5ff");
        grippers[i].visible = true;
      }
    }
    body.dataset.selected = String(i);
    showDetails(i);
    setShown(shown);
  }
})();
