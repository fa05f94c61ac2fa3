// The page: the built-in model on the browser's WebGPU adapter (crates/gastereo-web). With
// ?report it runs one pair (?left=URL&right=URL, else the Aloe pair) and posts what it got to
// /report/… of the server that serves it: how the browser test reads it back. ?max-binding=BYTES
// binds at most that much of a tensor at once (the test splits tensors with it); ?confidence
// ticks the confidence box.
import init, { Stereo } from './pkg/gastereo_web.js';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const reporting = params.has('report');
let stereo = null;
let pair = { left: null, right: null };

async function report(name, body) {
  if (reporting) await fetch('/report/' + name, { method: 'POST', body });
}

function status(text) {
  $('status').textContent = text;
}

async function noWebGPU(why) {
  const box = $('no-webgpu');
  box.hidden = false;
  box.textContent = 'This browser offers no WebGPU (' + why + '), which gastereo needs to run the model here. '
    + 'Chrome and Edge 113 or later have it on Windows, macOS and ChromeOS; on Linux start Chrome with '
    + '--enable-unsafe-webgpu; Firefox 141 or later has it on Windows, Safari 26 on macOS. '
    + 'Without a browser, the gastereo command runs the same model on any GPU or the CPU.';
  status('no WebGPU');
  $('controls').hidden = true;
  await report('status', 'no-webgpu: ' + box.textContent);
}

async function bytesOf(source) {
  if (source instanceof Blob) return new Uint8Array(await source.arrayBuffer());
  const response = await fetch(source);
  if (!response.ok) throw new Error(source + ': ' + response.status + ' ' + response.statusText);
  return new Uint8Array(await response.arrayBuffer());
}

function choose(left, right) {
  pair = { left, right };
  $('run').disabled = !(left && right && stereo);
}

function download(link, bytes, type) {
  if (link.href) URL.revokeObjectURL(link.href);
  link.href = URL.createObjectURL(new Blob([bytes], { type }));
}

function draw(canvas, width, height, rgba) {
  canvas.width = width;
  canvas.height = height;
  canvas.getContext('2d').putImageData(new ImageData(new Uint8ClampedArray(rgba), width, height), 0, 0);
}

async function run() {
  const { left, right } = pair;
  $('run').disabled = true;
  try {
    status('running…');
    const [l, r] = await Promise.all([bytesOf(left), bytesOf(right)]);
    $('left-view').src = URL.createObjectURL(new Blob([l]));
    stereo.confidence = $('confident').checked;
    const started = performance.now();
    const d = await stereo.infer(l, r);
    const ms = performance.now() - started;
    draw($('disparity'), d.width, d.height, d.rgba());
    $('confidence-view').hidden = !d.hasConfidence;
    $('confidence-downloads').hidden = !d.hasConfidence;
    if (d.hasConfidence) {
      draw($('confidence'), d.width, d.height, d.confidenceRgba());
      download($('conf-pfm'), d.confidencePfm(), 'application/octet-stream');
      download($('conf-png'), d.confidencePng16(), 'image/png');
    }
    $('scale').textContent = `disparity, ${d.width}×${d.height}: KITTI colours from 0 (black) to ${d.top.toFixed(1)} px (white)`;
    $('time').textContent = `${(ms / 1000).toFixed(2)} s`;
    $('summary').textContent = d.summary;
    download($('pfm'), d.pfm(), 'application/octet-stream');
    download($('png'), d.png16(), 'image/png');
    $('downloads').hidden = false;
    status('done');
    await report('disparity', new Uint8Array(d.values().buffer));
    if (d.hasConfidence) await report('confidence', new Uint8Array(d.confidenceValues().buffer));
    await report('status', JSON.stringify({
      adapter: $('adapter').textContent, ms, summary: d.summary, width: d.width, height: d.height,
    }));
  } catch (e) {
    status('failed: ' + (e.message || e));
    await report('status', 'error: ' + (e.message || e));
  } finally {
    $('run').disabled = false;
  }
}

async function main() {
  if (!navigator.gpu) return noWebGPU('navigator.gpu is absent');
  const adapter = await navigator.gpu.requestAdapter({ powerPreference: 'high-performance' });
  if (!adapter) return noWebGPU('requestAdapter found no adapter');
  const info = adapter.info || {};
  $('adapter').textContent = [info.vendor, info.architecture, info.device, info.description]
    .filter((s) => s).join(' ') || 'unnamed adapter';
  status('loading the model…');
  await init({ module_or_path: new URL('pkg/gastereo_web_bg.wasm', import.meta.url) });
  const weights = await bytesOf('model.safetensors');
  const maxBinding = params.has('max-binding') ? Number(params.get('max-binding')) : undefined;
  stereo = await Stereo.open(weights, 'the built-in model', maxBinding);
  $('model').textContent = stereo.model;
  status('ready: choose two images or the Aloe pair');
  choose(pair.left, pair.right);
  $('confident').checked = params.has('confidence');
  if (reporting) {
    choose(params.get('left') || 'aloe/left.png', params.get('right') || 'aloe/right.png');
    await run();
  }
}

$('left').addEventListener('change', (e) => choose(e.target.files[0], pair.right));
$('right').addEventListener('change', (e) => choose(pair.left, e.target.files[0]));
$('aloe').addEventListener('click', () => { choose('aloe/left.png', 'aloe/right.png'); run(); });
$('run').addEventListener('click', run);
const drop = $('drop');
drop.addEventListener('dragover', (e) => { e.preventDefault(); drop.classList.add('over'); });
drop.addEventListener('dragleave', () => drop.classList.remove('over'));
drop.addEventListener('drop', (e) => {
  e.preventDefault();
  drop.classList.remove('over');
  const files = [...e.dataTransfer.files].sort((a, b) => a.name.localeCompare(b.name));
  if (files.length !== 2) { status(`drop two images, not ${files.length}`); return; }
  choose(files[0], files[1]);
  run();
});
main().catch(async (e) => {
  status('failed: ' + (e.message || e));
  await report('status', 'error: ' + (e.message || e));
});
