// Loads an npr morph-target GLB with three.js GLTFLoader, plays its clip to frame 3 (at 24 fps) and
// prints the mesh and clip summary and vertex 0 after morphing, to compare with the frame's OBJ.
import fs from 'fs';
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';
import * as THREE from 'three';
const f = process.argv[2];
const buf = fs.readFileSync(f);
const ab = buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength);
new GLTFLoader().parse(ab, '', (gltf) => {
  let mesh = null;
  gltf.scene.traverse(o => { if (o.isMesh) mesh = o; });
  const pos = mesh.geometry.attributes.position;
  const morph = mesh.geometry.morphAttributes.position;
  const clip = gltf.animations[0];
  // Play the clip to frame 3 and read vertex 0 after morphing.
  const mixer = new THREE.AnimationMixer(mesh);
  mixer.clipAction(clip).play();
  mixer.setTime(3 / 24);
  const w = mesh.morphTargetInfluences;
  const k = w.indexOf(Math.max(...w));
  const v0 = [0,1,2].map(c => pos.getComponent(0, c) + morph[k].getComponent(0, c));
  console.log(JSON.stringify({vertices: pos.count, morphTargets: morph.length, names: Object.keys(mesh.morphTargetDictionary).slice(0,2), clip: clip.name, duration: clip.duration, tracks: clip.tracks.length, activeTargetAt3: k, weight: w[k], vertex0: v0}));
}, (e) => { console.error('error', e); process.exit(1); });
