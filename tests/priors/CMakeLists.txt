hislam_add_test(NAME priors_test
  SRCS monocular_priors_test.cc ground_truth_priors_test.cc
  DEPS hislam_priors hislam_io)
hislam_add_test(NAME prior_model_test
  SRCS prior_model_test.cc
  DEPS hislam_prior_model)
