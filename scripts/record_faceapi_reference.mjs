// Run the original face-api.js expression network (pure-JS @tensorflow/tfjs, CPU backend) on the
// inputs written by scripts/record_faceapi_reference.py, and write its outputs as JSON.
//
//   node scripts/record_faceapi_reference.mjs NODE_DIR inputs.json outputs.json
//
// NODE_DIR holds node_modules with @vladmandic/face-api, @tensorflow/tfjs and
// @tensorflow/tfjs-backend-wasm (face-api's node-wasm build requires it; the CPU backend is used):
//   mkdir -p NODE_DIR && cd NODE_DIR && npm install @vladmandic/face-api @tensorflow/tfjs @tensorflow/tfjs-backend-wasm
//
// Each input is an RGB uint8 image of any size; it goes through face-api's own preprocessing
// (NetInput.toBatchTensor(112, true): pad to a centred square, bilinear resize to 112) and
// network (FaceExpressionNet.forward: softmax probabilities). The preprocessed 112x112x3 tensor
// (0..255, before normalisation) is written too.
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';

const [nodeDir, inFile, outFile] = process.argv.slice(2);
if (!outFile) {
  console.error('usage: node record_faceapi_reference.mjs NODE_DIR inputs.json outputs.json');
  process.exit(2);
}
const require = createRequire(path.resolve(nodeDir, 'package.json'));
const tf = require('@tensorflow/tfjs');
const faceapi = require('@vladmandic/face-api/dist/face-api.node-wasm.js');
await tf.setBackend('cpu');
await tf.ready();

const pkg = path.dirname(require.resolve('@vladmandic/face-api/package.json'));
const modelDir = path.join(pkg, 'model');
await faceapi.nets.faceExpressionNet.loadFromDisk(modelDir);
const net = faceapi.nets.faceExpressionNet;

const inputs = JSON.parse(fs.readFileSync(inFile, 'utf8'));
const outputs = [];
for (const item of inputs) {
  const pixels = Uint8Array.from(Buffer.from(item.data, 'base64'));
  const image = tf.tensor3d(pixels, [item.h, item.w, 3], 'int32');
  const netInput = await faceapi.toNetInput(image);
  const batch = netInput.toBatchTensor(112, true);
  const pre = Array.from(await batch.data());
  const probs = await net.forward(image);
  outputs.push({ name: item.name, probs: Array.from(await probs.data()), pre });
  tf.dispose([image, batch, probs]);
}
fs.writeFileSync(outFile, JSON.stringify({
  tfjs: tf.version.tfjs,
  faceapi: faceapi.version,
  backend: tf.getBackend(),
  labels: faceapi.FACE_EXPRESSION_LABELS,
  outputs,
}));
console.log(`${outputs.length} inputs, backend ${tf.getBackend()}, tfjs ${tf.version.tfjs}, face-api ${faceapi.version}`);
