// Validates every document of the given Kubernetes manifests against the API schema of its kind and
// apiVersion (the kubernetes-models package: the Kubernetes OpenAPI schemas compiled to validators), for
// scripts/k8s_check.sh. Catches wrong types, missing required fields and bad enum values; an unknown field
// name passes (the schemas allow additional properties; a cluster's `kubectl apply --validate=strict` does
// not). Exit status 1 if any document fails or names a kind without a schema.
import fs from "node:fs";
import yaml from "js-yaml";

let failures = 0;
let checked = 0;
for (const file of process.argv.slice(2)) {
  for (const doc of yaml.loadAll(fs.readFileSync(file, "utf8"))) {
    if (doc == null) continue;
    const label = `${file}: ${doc.kind} ${doc.metadata?.name ?? "(no name)"}`;
    const module = `kubernetes-models/${doc.apiVersion}/${doc.kind}`;  // "v1/Service", "apps/v1/Deployment"
    let Model;
    try {
      Model = (await import(module))[doc.kind];
    } catch (error) {
      console.log(`${label}: no schema for ${doc.apiVersion} ${doc.kind}`);
      ++failures;
      continue;
    }
    try {
      new Model(doc).validate();
      ++checked;
      console.log(`${label}: valid`);
    } catch (error) {
      ++failures;
      console.log(`${label}: INVALID ${error.message}`);
    }
  }
}
console.log(`k8s_documents_valid ${checked}\nk8s_documents_invalid ${failures}`);
process.exit(failures > 0 ? 1 : 0);
