// The 3-D view: mesh, estimated / odometry / ground-truth trajectories, sub-map frames and graph edges, with
// one toggle per layer. three.js comes from the page's import map (inlined data: URLs, no network).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const data = window.rgbdslamData || JSON.parse(document.getElementById('report-data').textContent);
const palette = window.rgbdslamPalette || ['#1f77b4', '#d62728', '#2ca02c', '#9467bd'];
const canvas = document.getElementById('canvas');
const message = document.getElementById('viewer-message');
const api = { ready: false, layers: [], error: null };
window.rgbdslamReport = api;

function decode(b64, Type) {
  const bin = atob(b64 || '');
  const bytes = new Uint8Array(bin.length);
  for (let i = 0; i < bin.length; ++i) bytes[i] = bin.charCodeAt(i);
  return new Type(bytes.buffer, 0, bytes.byteLength / Type.BYTES_PER_ELEMENT);
}

function lineObject(track, colour, dashed) {
  const p = new Float32Array(track.p);
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(p, 3));
  const m = dashed ? new THREE.LineDashedMaterial({ color: colour, dashSize: 0.03, gapSize: 0.02 })
                   : new THREE.LineBasicMaterial({ color: colour });
  const line = new THREE.Line(g, m);
  if (dashed) line.computeLineDistances();
  return line;
}

function meshObject(mesh) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(decode(mesh.vertices, Float32Array), 3));
  g.setIndex(new THREE.BufferAttribute(decode(mesh.indices, Uint32Array), 1));
  const rgb = decode(mesh.colours, Uint8Array);
  let material;
  if (rgb.length === mesh.vertex_count * 3 && rgb.length > 0) {
    const c = new Float32Array(rgb.length);  // sRGB bytes -> linear floats (three.js works in linear sRGB)
    const lut = new Float32Array(256);
    for (let i = 0; i < 256; ++i) lut[i] = new THREE.Color().setRGB(i / 255, 0, 0, THREE.SRGBColorSpace).r;
    for (let i = 0; i < rgb.length; ++i) c[i] = lut[rgb[i]];
    g.setAttribute('color', new THREE.BufferAttribute(c, 3));
    material = new THREE.MeshLambertMaterial({ vertexColors: true, side: THREE.DoubleSide });
  } else {
    material = new THREE.MeshLambertMaterial({ color: 0xbfbfbf, side: THREE.DoubleSide });
  }
  g.computeVertexNormals();
  return new THREE.Mesh(g, material);
}

function submapObject(graph, size) {
  const group = new THREE.Group();
  for (const m of graph.nodes) {
    const axes = new THREE.AxesHelper(size);
    axes.matrixAutoUpdate = false;
    axes.matrix.fromArray(m);
    group.add(axes);
  }
  return group;
}

function edgeObject(graph, loops, colour) {
  const p = [];
  for (const e of graph.edges) {
    if (e.loop !== loops) continue;
    const a = new THREE.Vector3().setFromMatrixPosition(new THREE.Matrix4().fromArray(graph.nodes[e.from]));
    const b = new THREE.Vector3().setFromMatrixPosition(new THREE.Matrix4().fromArray(graph.nodes[e.to]));
    p.push(a.x, a.y, a.z, b.x, b.y, b.z);
  }
  if (!p.length) return null;
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(new Float32Array(p), 3));
  return new THREE.LineSegments(g, new THREE.LineBasicMaterial({ color: colour }));
}

try {
  const renderer = new THREE.WebGLRenderer({ canvas, antialias: true, preserveDrawingBuffer: true });
  renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
  const scene = new THREE.Scene();
  scene.background = new THREE.Color(0x20262e);
  scene.add(new THREE.HemisphereLight(0xffffff, 0x606060, 2.2));
  const sun = new THREE.DirectionalLight(0xffffff, 1.2);
  sun.position.set(0.3, -1, -0.6);  // camera frames are y-down: "up" is -y
  scene.add(sun);

  // Scene extent from the trajectories (and meshes): sizes of the helpers scale with it.
  const extent = new THREE.Box3();
  for (const r of data.runs)
    for (const key of ['trajectory', 'groundtruth'])
      if (r[key]) for (let i = 0; i + 2 < r[key].p.length; i += 3) extent.expandByPoint(new THREE.Vector3(r[key].p[i], r[key].p[i + 1], r[key].p[i + 2]));
  const span = extent.isEmpty() ? 1 : Math.max(0.2, extent.getSize(new THREE.Vector3()).length());

  const layersBox = document.getElementById('layers');
  function addLayer(id, label, object, colour, visible) {
    if (!object) return;
    object.visible = visible;
    scene.add(object);
    const layer = { id, label, object };
    api.layers.push(layer);
    return layer;
  }
  data.runs.forEach((r, i) => {
    const colour = palette[i % palette.length];
    const prefix = `run${i}`;
    const first = i === 0;
    const fs = document.createElement('fieldset');
    const legend = document.createElement('legend');
    legend.textContent = r.name;
    fs.append(legend);
    const entries = [];
    if (r.mesh && r.mesh.triangle_count > 0) entries.push(addLayer(`${prefix}.mesh`, `mesh (${r.mesh.triangle_count} triangles)`, meshObject(r.mesh), '#bbbbbb', first));
    if (r.trajectory) entries.push(addLayer(`${prefix}.trajectory`, 'estimated trajectory', lineObject(r.trajectory, colour, false), colour, true));
    if (r.odometry) entries.push(addLayer(`${prefix}.odometry`, 'odometry (before the back-end)', lineObject(r.odometry, '#ffbb55', true), '#ffbb55', false));
    if (r.groundtruth) entries.push(addLayer(`${prefix}.groundtruth`, 'ground truth', lineObject(r.groundtruth, '#f2f2f2', false), '#f2f2f2', first));
    if (r.graph && r.graph.nodes.length) {
      entries.push(addLayer(`${prefix}.submaps`, `sub-map frames (${r.graph.nodes.length})`, submapObject(r.graph, span * 0.03), '#55cc55', true));
      entries.push(addLayer(`${prefix}.sequential`, 'sequential edges', edgeObject(r.graph, false, 0x8899aa), '#8899aa', false));
      entries.push(addLayer(`${prefix}.loops`, 'loop edges', edgeObject(r.graph, true, 0xff44cc), '#ff44cc', true));
    }
    for (const layer of entries.filter(Boolean)) {
      const label = document.createElement('label');
      const box = document.createElement('input');
      box.type = 'checkbox';
      box.checked = layer.object.visible;
      box.dataset.layer = layer.id;
      box.addEventListener('change', () => { layer.object.visible = box.checked; render(); });
      const sw = document.createElement('span');
      sw.className = 'swatch';
      sw.style.background = ({ mesh: '#bbbbbb', trajectory: colour, odometry: '#ffbb55', groundtruth: '#f2f2f2', submaps: '#55cc55', sequential: '#8899aa', loops: '#ff44cc' })[layer.id.split('.')[1]];
      label.append(box, sw, document.createTextNode(layer.label));
      fs.append(label);
    }
    layersBox.append(fs);
  });

  const camera = new THREE.PerspectiveCamera(50, 1, 0.01, 1000);
  camera.up.set(0, -1, 0);
  const controls = new OrbitControls(camera, canvas);
  controls.enableDamping = false;

  function frameAll() {
    const box = new THREE.Box3();
    for (const l of api.layers) if (l.object.visible) box.expandByObject(l.object);
    if (box.isEmpty()) box.copy(extent.isEmpty() ? new THREE.Box3(new THREE.Vector3(-1, -1, -1), new THREE.Vector3(1, 1, 1)) : extent);
    const centre = box.getCenter(new THREE.Vector3());
    const radius = Math.max(0.1, box.getSize(new THREE.Vector3()).length() / 2);
    const dist = (radius / Math.tan(THREE.MathUtils.degToRad(camera.fov / 2))) * 0.7;
    // From behind the first camera and above it (its view is +z, up is -y).
    camera.position.copy(centre).add(new THREE.Vector3(0.35, -0.75, -1).normalize().multiplyScalar(dist));
    camera.near = dist / 200;
    camera.far = dist * 20;
    camera.updateProjectionMatrix();
    controls.target.copy(centre);
    controls.update();
  }

  function render() {
    renderer.render(scene, camera);
  }
  function resize() {
    const w = canvas.clientWidth || 800, h = canvas.clientHeight || 560;
    renderer.setSize(w, h, false);
    camera.aspect = w / h;
    camera.updateProjectionMatrix();
    render();
  }
  controls.addEventListener('change', render);
  canvas.addEventListener('dblclick', () => { frameAll(); render(); });
  new ResizeObserver(resize).observe(canvas);
  frameAll();
  resize();
  if (!api.layers.length) message.textContent = 'Nothing to show: the run has no trajectory, mesh or graph.';

  api.setLayer = (id, visible) => {
    const box = layersBox.querySelector(`input[data-layer="${id}"]`);
    if (!box) throw new Error(`no layer ${id}`);
    if (box.checked !== visible) box.click();
    return api.layers.find((l) => l.id === id).object.visible;
  };
  api.state = () => api.layers.map((l) => ({ id: l.id, visible: l.object.visible }));
  api.render = render;
  api.ready = true;
  document.body.dataset.viewer = 'ready';
} catch (e) {
  api.error = String(e && e.message ? e.message : e);
  message.textContent = `3-D view unavailable: ${api.error}`;
  document.body.dataset.viewer = 'error';
  console.error('rgbdslam report: 3-D view failed:', e);
}
