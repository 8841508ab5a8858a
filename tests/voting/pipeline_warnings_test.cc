// What a pipeline says before the first frame (pipeline/pipeline.h): a network that knows none
// of the dataset's objects, or is built for another image size.
#include <gtest/gtest.h>

#include <string>

#include "posevote/pipeline/pipeline.h"

namespace posevote::pipeline {
namespace {

PipelineOptions LearnedOptions(std::initializer_list<std::pair<const char*, const char*>> params) {
  PipelineOptions options;
  options.predictor.type = "predictor/learned";
  options.predictor.params = config::ConfigNode::Map();
  for (const auto& [key, value] : params) options.predictor.params.Set(key, config::ConfigNode::Scalar(value));
  return options;
}

ObjectSet Objects(std::initializer_list<int> ids) {
  ObjectSet objects;
  for (const int id : ids) objects[id].obj_id = id;
  return objects;
}

TEST(PipelineWarnings, NetworkThatKnowsNoneOfTheObjects) {
  const PipelineOptions seven = LearnedOptions({{"num_classes", "7"}});
  EXPECT_EQ(UnknownObjectsWarning(seven, Objects({12, 13})),
            "the network (predictor/learned, num_classes 7) knows objects 1-6; none of the dataset's objects (12, "
            "13) is among them, so it will find none: train it on these objects (posevote train), or use a network "
            "trained on them");
  EXPECT_EQ(UnknownObjectsWarning(seven, Objects({6, 12})), "");  // object 6 is class 6
  EXPECT_EQ(UnknownObjectsWarning(seven, Objects({})), "");
  EXPECT_NE(UnknownObjectsWarning(LearnedOptions({{"num_classes", "2"}}), Objects({2})).find("knows object 1;"),
            std::string::npos);
  // A predictor without num_classes (the oracle, replay) takes any object.
  EXPECT_EQ(UnknownObjectsWarning(LearnedOptions({}), Objects({12})), "");
}

TEST(PipelineWarnings, NetworkBuiltForAnotherImageSize) {
  const PipelineOptions tiny = LearnedOptions({{"image_width", "160"}, {"image_height", "120"}});
  const std::string warning = ImageSizeWarning(tiny, 640, 480);
  EXPECT_NE(warning.find("the network (predictor/learned) is built for 160×120 images, the dataset's are 640×480: it "
                         "will refuse every frame"),
            std::string::npos)
      << warning;
  EXPECT_EQ(ImageSizeWarning(tiny, 160, 120), "");
  EXPECT_EQ(ImageSizeWarning(LearnedOptions({}), 640, 480), "");
}

}  // namespace
}  // namespace posevote::pipeline
