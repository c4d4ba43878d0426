// The page's 3-D view (docs/web.md): the newest frame set's markers, coloured by segment, and
// the solved segments' frames, from the 'markers' events of the page's event stream (app.js
// passes them on as a 'handscan-markers' window event); and the newest fused one-shot mesh,
// GET /api/mesh (binary PLY; 204 while there is none). Drag to turn, wheel to zoom.
// three.js r111 with its OrbitControls and PLYLoader, from Debian's libjs-three, compiled into
// handscand; without them the panel says so.
(function () {
  'use strict';
  const box = document.getElementById('view3d');
  const note = document.getElementById('view3d-note');
  if (!box || !note) return;
  if (typeof window.THREE === 'undefined' || !THREE.OrbitControls || !THREE.PLYLoader) {
    note.textContent = 'three.js is not available on this daemon: no 3-D view.';
    return;
  }
  let renderer;
  try {
    renderer = new THREE.WebGLRenderer({ antialias: true });
  } catch (e) {
    note.textContent = 'This browser has no WebGL: no 3-D view.';
    return;
  }
  note.textContent = 'Waiting for a frame set with markers (a session with the markers stage).';
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0xf4f6f8);
  const camera = new THREE.PerspectiveCamera(40, 1, 1, 10000);
  camera.up.set(0, 0, 1);
  camera.position.set(0, -700, 450);
  scene.add(new THREE.AmbientLight(0xffffff, 0.6));
  const sun = new THREE.DirectionalLight(0xffffff, 0.6);
  sun.position.set(300, -500, 800);
  scene.add(sun);
  box.appendChild(renderer.domElement);
  const controls = new THREE.OrbitControls(camera, renderer.domElement);
  controls.addEventListener('change', draw);

  const markers = new THREE.Points(new THREE.BufferGeometry(),
    new THREE.PointsMaterial({ size: 6, sizeAttenuation: false, vertexColors: THREE.VertexColors }));
  scene.add(markers);
  const frames = new THREE.Group();
  scene.add(frames);
  let mesh = null;
  let framed = false;

  function colourOf(segment) {
    if (!segment) return new THREE.Color(0x888888);
    let h = 0;
    for (let i = 0; i < segment.length; ++i) h = (h * 31 + segment.charCodeAt(i)) >>> 0;
    return new THREE.Color().setHSL((h % 360) / 360, 0.7, 0.45);
  }

  function resize() {
    const w = box.clientWidth || 400;
    const h = box.clientHeight || 300;
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    draw();
  }

  function draw() { renderer.render(scene, camera); }

  function showMarkers(r) {
    const list = (r.markers || []);
    const pos = new Float32Array(list.length * 3);
    const col = new Float32Array(list.length * 3);
    list.forEach((m, i) => {
      pos.set([m.x, m.y, m.z], 3 * i);
      const c = colourOf(m.segment);
      col.set([c.r, c.g, c.b], 3 * i);
    });
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    g.setAttribute('color', new THREE.BufferAttribute(col, 3));
    markers.geometry.dispose();
    markers.geometry = g;
    while (frames.children.length) frames.remove(frames.children[0]);
    let solved = 0;
    (r.segments || []).forEach((s) => {
      if (!s.valid) return;
      ++solved;
      const axes = new THREE.AxesHelper(15);
      axes.position.set(s.tx, s.ty, s.tz);
      axes.quaternion.set(s.qx, s.qy, s.qz, s.qw);
      frames.add(axes);
    });
    box.dataset.markers = String(list.length);
    box.dataset.segments = String(solved);
    box.dataset.seq = String(r.seq);
    note.textContent = `set ${r.seq}: ${list.length} markers, ${solved} segments solved`;
    if (!framed && list.length) {
      g.computeBoundingSphere();
      const s = g.boundingSphere;
      controls.target.copy(s.center);
      camera.position.set(s.center.x, s.center.y - 3 * s.radius - 50, s.center.z + 2 * s.radius + 30);
      controls.update();
      framed = true;
    }
    draw();
  }

  window.addEventListener('handscan-markers', (ev) => {
    let r;
    try { r = JSON.parse(ev.detail); } catch (e) { return; }
    showMarkers(r);
  });

  let meshBusy = false;
  async function refreshMesh() {
    if (meshBusy || document.hidden) return;
    meshBusy = true;
    try {
      const res = await fetch('/api/mesh', { credentials: 'same-origin', cache: 'no-store' });
      if (res.status === 200) {
        const g = new THREE.PLYLoader().parse(await res.arrayBuffer());
        g.computeVertexNormals();
        if (mesh) { scene.remove(mesh); mesh.geometry.dispose(); }
        mesh = new THREE.Mesh(g, new THREE.MeshLambertMaterial({ color: 0xd9a58a, side: THREE.DoubleSide }));
        scene.add(mesh);
        box.dataset.meshVertices = String(g.attributes.position.count);
        draw();
      }
    } catch (e) { /* the next refresh tries again */ }
    meshBusy = false;
  }

  window.addEventListener('resize', resize);
  resize();
  setInterval(refreshMesh, 5000);
})();
