# The deployment files (deploy/docker-compose*.yml, deploy/k8s/) are checked for validity.
add_test(NAME DeployConfig.ComposeAndKubernetesFilesAreValid
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/deploy_config_test.sh ${PROJECT_SOURCE_DIR})
set_tests_properties(DeployConfig.ComposeAndKubernetesFilesAreValid PROPERTIES TIMEOUT 120)
