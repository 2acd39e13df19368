// Run the original face-api.js face recognition network (pure-JS @tensorflow/tfjs, CPU backend) on
// the crops written by scripts/record_face_recognition_reference.py, and write its descriptors as JSON.
//
//   node scripts/record_face_recognition_reference.mjs NODE_DIR inputs.json outputs.json
//
// NODE_DIR holds node_modules with @vladmandic/face-api, @tensorflow/tfjs and
// @tensorflow/tfjs-backend-wasm (face-api's node-wasm build requires it; the CPU backend is used):
//   mkdir -p NODE_DIR && cd NODE_DIR && npm install @vladmandic/face-api @tensorflow/tfjs @tensorflow/tfjs-backend-wasm
//
// Each input is an RGB uint8 crop of any size; face-api's own computeFaceDescriptor preprocesses it
// (NetInput.toBatchTensor(150, true): pad to a centred square, bilinear resize to 150, mean RGB
// subtracted, / 255) and runs FaceRecognitionNet: 128 numbers.
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';

const [nodeDir, inFile, outFile] = process.argv.slice(2);
if (!outFile) {
  console.error('usage: node record_face_recognition_reference.mjs NODE_DIR inputs.json outputs.json');
  process.exit(2);
}
const require = createRequire(path.resolve(nodeDir, 'package.json'));
const tf = require('@tensorflow/tfjs');
const faceapi = require('@vladmandic/face-api/dist/face-api.node-wasm.js');
await tf.setBackend('cpu');
await tf.ready();

const pkg = path.dirname(require.resolve('@vladmandic/face-api/package.json'));
await faceapi.nets.faceRecognitionNet.loadFromDisk(path.join(pkg, 'model'));
const net = faceapi.nets.faceRecognitionNet;

const inputs = JSON.parse(fs.readFileSync(inFile, 'utf8'));
const outputs = [];
for (const item of inputs) {
  const pixels = Uint8Array.from(Buffer.from(item.data, 'base64'));
  const image = tf.tensor3d(pixels, [item.h, item.w, 3], 'int32');
  const descriptor = await net.computeFaceDescriptor(image);
  outputs.push({ name: item.name, descriptor: Array.from(descriptor) });
  tf.dispose(image);
}
fs.writeFileSync(outFile, JSON.stringify({
  tfjs: tf.version.tfjs,
  faceapi: faceapi.version,
  backend: tf.getBackend(),
  outputs,
}));
console.log(`${outputs.length} crops, backend ${tf.getBackend()}, tfjs ${tf.version.tfjs}, face-api ${faceapi.version}`);
